"""Episode statistics from torchrl's RewardSum and StepCounter: each ended episode's return is measured, and the
transforms change neither the data nor the networks."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from snakerl import make_env
from snakerl.config import BudgetConfig, ControllerConfig, PPOConfig
from snakerl.controllers import build_controller
from snakerl.training import collectors
from snakerl.training.collectors import EPISODE_LENGTH, EPISODE_RETURN, make_collector
from snakerl.training.learners import make_learner
from snakerl.training.loop import Trainer, batch_metrics

NUM_ENVS, STEPS = 2, 16  # a batch: 2 snakes x 16 steps
FRAMES = NUM_ENVS * STEPS
PPO = PPOConfig(minibatch_size=16, epochs=1)


def c1(env_cfg):
    torch.manual_seed(7)
    return build_controller(ControllerConfig(name="ppoc_cpg", hidden=16, layers=2), env_cfg)


def trainer(run_dir: Path, env_cfg, checkpoint_every: int = 1):
    ctl = c1(env_cfg)
    budget = BudgetConfig(num_envs=NUM_ENVS, frames_per_batch=FRAMES, checkpoint_every=checkpoint_every)
    return Trainer(run_dir, make_env(env_cfg, NUM_ENVS, seed=0), ctl, {"C1": make_learner(ctl, "C1", PPO)}, budget,
                   seed=3), ctl


# ------------------------------------------------------------------------------------------- episode statistics
def test_each_ended_episode_has_its_own_return_and_length(env_config):
    env_cfg = env_config("free", "env.episode_steps=8")  # two whole episodes per snake in a batch
    collector = make_collector(None, make_env(env_cfg, NUM_ENVS, seed=0), c1(env_cfg).policy, FRAMES, FRAMES, 0)
    batch = next(iter(collector))
    collector.shutdown()
    nxt = batch["next"]
    ended = nxt["done"].squeeze(-1)
    assert ended.sum(1).tolist() == [2, 2]
    sums = nxt["reward"].squeeze(-1).reshape(NUM_ENVS, 2, 8).sum(-1)  # per snake, per episode
    assert torch.allclose(nxt[EPISODE_RETURN].squeeze(-1)[ended].reshape(NUM_ENVS, 2), sums, rtol=1e-5, atol=1e-6)
    assert nxt[EPISODE_LENGTH].squeeze(-1)[ended].tolist() == [8] * 4
    row = batch_metrics(batch, env_cfg.episode_steps, env_cfg.control_dt)
    assert row[EPISODE_RETURN] == pytest.approx(float(sums.mean()), rel=1e-5)
    assert row[EPISODE_LENGTH] == 8.0
    unended = batch_metrics(batch[:, :7], env_cfg.episode_steps, env_cfg.control_dt)  # no episode ends in it
    assert EPISODE_RETURN not in unended and EPISODE_LENGTH not in unended
    assert unended["episode_reward"] == unended["episode_reward"]  # the estimate is always there


def test_episode_statistics_change_neither_the_data_nor_the_networks(tmp_path, env_config, monkeypatch):
    """Two segments of two batches with 12-step episodes (ending inside batches and across them), trained with
    and without the transforms: bit-identical networks, and the same history but for the new keys."""
    env_cfg = env_config("free", "env.episode_steps=12")
    with_stats, ctl_with = trainer(tmp_path / "with", env_cfg, checkpoint_every=2)
    with_stats.phase("pretrain", "C1", 4 * FRAMES)
    monkeypatch.setattr(collectors, "with_episode_stats", lambda env: env)
    bare, ctl_bare = trainer(tmp_path / "bare", env_cfg, checkpoint_every=2)
    bare.phase("pretrain", "C1", 4 * FRAMES)
    a, b = ctl_with["c1"].state_dict(), ctl_bare["c1"].state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert all(EPISODE_RETURN in row for row in with_stats.state.history)
    assert not any(EPISODE_RETURN in row for row in bare.state.history)
    stripped = [{k: v for k, v in row.items() if k not in (EPISODE_RETURN, EPISODE_LENGTH)}
                for row in with_stats.state.history]
    assert json.dumps(stripped) == json.dumps(bare.state.history)  # json: nan rows compare equal
