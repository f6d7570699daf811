"""Training stops, keeping its last good checkpoint, on a non-finite loss and on physics that diverges on most
steps, with a message naming the phase, the iteration and the loss term."""

from __future__ import annotations

import math

import pytest
import torch

from snakerl import make_env
from snakerl.config import BudgetConfig, ControllerConfig, PPOConfig
from snakerl.controllers import build_controller
from snakerl.training.learners import make_learner
from snakerl.training.loop import CHECKPOINT, RunStopped, Trainer

NUM_ENVS, FRAMES = 2, 64
BUDGET = BudgetConfig(num_envs=NUM_ENVS, frames_per_batch=FRAMES, checkpoint_every=1)


def pretrain_trainer(run_dir, env_cfg):
    torch.manual_seed(0)
    ctl = build_controller(ControllerConfig(name="ppoc_cpg", hidden=16, layers=2), env_cfg)
    env = make_env(env_cfg, NUM_ENVS, seed=0, policy=ctl.policy)
    learner = make_learner(ctl, "C1", PPOConfig(minibatch_size=32, epochs=1))
    return Trainer(run_dir, env, ctl, {"C1": learner}, BUDGET, seed=0), ctl


def test_non_finite_loss_stops_and_keeps_the_last_good_checkpoint(tmp_path, env_config):
    trainer, ctl = pretrain_trainer(tmp_path, env_config("free"))
    trainer.phase("A", "C1", FRAMES)
    good = (tmp_path / CHECKPOINT).read_bytes()
    with torch.no_grad():  # an overflowing critic, as a diverging update leaves it; the actions stay finite
        ctl["c1"].critic.net[-1].bias.fill_(math.inf)
    with pytest.raises(RunStopped, match=r"B iteration 2: non-finite loss term C1/loss_\w+") as stopped:
        trainer.phase("B", "C1", 2 * FRAMES)
    assert str(tmp_path / CHECKPOINT) in str(stopped.value)
    assert (tmp_path / CHECKPOINT).read_bytes() == good
    assert not (tmp_path / "c1.pt").exists()


def test_diverging_physics_stops_the_run(tmp_path, env_config):
    env_cfg = env_config("free")
    env_cfg.robot.pneumatics.max_torque = 1e3  # past validation (which refuses it), as if the limit were wrong
    trainer, _ = pretrain_trainer(tmp_path, env_cfg)
    with pytest.raises(RunStopped, match=r"pretrain iteration 1: \d+ of 64 snake steps diverged"):
        trainer.phase("pretrain", "C1", 2 * FRAMES)
    assert not (tmp_path / CHECKPOINT).exists()
