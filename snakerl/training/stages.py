"""The training stages, each in its own directory under the run directory, registered in ``STAGES``.

- ``pretrain``: C1 alone (PPOC-CPG) in the obstacle-free scenario, with a curriculum over the accepting radius.
- ``vanilla``: the vanilla PPO baseline, same scenario, same budget, chamber commands without a CPG.
- ``fictitious_play``: Algorithm 1 in the obstacle field, from the pretrained C1 and a random R2.
- ``single_player``: the Fig. 8 baseline, C1 alone continuing to train in the obstacle field for as many
  steps as fictitious play used.
- ``single_player_damped`` (not in the pipeline; an ablation): the same, through the mixer with R2 held at
  u2 = 0.5, so that it shares the pair's damping of triggered steps.
- ``train``: any registered controller (``controller=NAME``) trained alone with its one learner in the training
  scenario for ``budget.train_frames``, into ``train_<name>/``; evaluation gives it a row of its own.
Each stage runs in the scenario of its role (``scenarios.free|train|test``) and ends by writing its final
networks (the files its controller's spec names) beside its checkpoint.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable

import torch

from snakerl import make_env
from snakerl.config import PLAYERS, Config, ConfigError, EnvConfig
from snakerl.controllers import (Controller, as_controller, build_controller, hold_r2_neutral, load_networks,
                                 save_networks, spec_of)
from snakerl.registry import Registry
from snakerl.training.checkpoint import write_text_atomic
from snakerl.training.learners import make_learner
from snakerl.training.loop import Trainer, phase_value


@dataclass(frozen=True)
class Stage:
    run: Callable[[Config, EnvConfig, Path], Path]
    role: str  # the scenario role it runs in: free | train | test


STAGES: Registry[Stage] = Registry("stage")


def stage(name: str, role: str):
    """Register the decorated function as stage ``name``, run in the scenario of ``role``."""

    def register(run: Callable[[Config, EnvConfig, Path], Path]):
        STAGES.register(name, Stage(run, role))
        return run

    return register


def _controller_cfg(cfg: Config, name: str):
    """The run's controller settings for controller ``name`` (the configured one, or one of the paper's)."""
    return cfg.controller if name == cfg.controller.name else as_controller(cfg.controller, name)


def _controller(cfg: Config, name: str, env_cfg: EnvConfig) -> Controller:
    """Controller ``name``, its initial weights drawn from the run's seed."""
    torch.manual_seed(cfg.seed)
    return build_controller(_controller_cfg(cfg, name), env_cfg)


def train_alone(cfg: Config, env_cfg: EnvConfig, out: Path, name: str, frames: int, title: str,
                curriculum: float | None = None) -> Path:
    """Controller ``name`` trained from scratch with its one learner for ``frames`` env steps, into ``out``."""
    spec = spec_of(_controller_cfg(cfg, name))
    if len(spec.players) != 1:
        raise ConfigError(f"controller={name!r} is invalid for training alone: it has the players "
                          f"{'|'.join(p.name for p in spec.players)}; allowed a controller with one player "
                          "(contact_aware trains by stage=fictitious_play)")
    env_cfg = replace(env_cfg, actuation=spec.actuation)
    controller = _controller(cfg, name, env_cfg)
    player = spec.players[0]
    env = make_env(env_cfg, cfg.budget.num_envs, cfg.seed, policy=controller.policy)
    trainer = Trainer(out, env, controller, {player.name: make_learner(controller, player, cfg.algo.ppo)},
                      cfg.budget, cfg.seed, curriculum, title, collector=cfg.collector, logger=cfg.logger)
    trainer.phase(out.name, player.name, frames)
    trainer.close()
    save_networks(controller, out)
    return out


@stage("pretrain", "free")
def pretrain(cfg: Config, env_cfg: EnvConfig, run_dir: Path) -> Path:
    return train_alone(cfg, env_cfg, run_dir / "pretrain", "ppoc_cpg", cfg.budget.pretrain_frames,
                       "pretrain: PPOC-CPG, obstacle-free", cfg.algo.curriculum_success)


@stage("vanilla", "free")
def vanilla(cfg: Config, env_cfg: EnvConfig, run_dir: Path) -> Path:
    return train_alone(cfg, env_cfg, run_dir / "vanilla", "vanilla_ppo", cfg.budget.vanilla_frames,
                       "vanilla PPO, obstacle-free", cfg.algo.curriculum_success)


@stage("train", "train")
def train(cfg: Config, env_cfg: EnvConfig, run_dir: Path) -> Path:
    name = cfg.controller.name
    return train_alone(cfg, env_cfg, run_dir / f"train_{name}", name, cfg.budget.train_frames,
                       f"train: {name}, {env_cfg.scenario}")


def reward_settled(epsilon: float, patience: int):
    """A phase's stop rule: the episode-reward change stayed below epsilon for ``patience`` iterations."""

    def stop(rows: list[dict]) -> bool:
        if len(rows) <= patience:
            return False
        rewards = [r["episode_reward"] for r in rows[-patience - 1:]]
        return all(abs(b - a) < epsilon for a, b in zip(rewards, rewards[1:]))

    return stop


def values_settled(before: tuple[float, float], after: tuple[float, float], epsilon: float) -> bool:
    """Algorithm 1's stop test |V^i - V^{i-1}| <= epsilon on two (value, standard error) pairs, read as: the
    change's 95% interval (normal, independent errors) lies inside [-epsilon, epsilon], so that noise alone
    does not end the game (an unknown error never does)."""
    change = abs(after[0] - before[0])
    half_width = 1.96 * math.hypot(before[1], after[1])
    return bool(change + half_width <= epsilon)


@stage("fictitious_play", "train")
def fictitious_play(cfg: Config, env_cfg: EnvConfig, run_dir: Path) -> Path:
    """Algorithm 1: V^0 from the frozen pair, then alternate best responses until V settles or N rounds."""
    out = run_dir / "fictitious_play"
    fp = cfg.algo.fp
    controller = _controller(cfg, "contact_aware", env_cfg)
    load_networks(controller, run_dir / "pretrain", ["c1"])  # pi_1^0; R2 starts random (pi_2^0)
    env = make_env(env_cfg, cfg.budget.num_envs, cfg.seed, policy=controller.policy)
    learners = {p: make_learner(controller, p, cfg.algo.ppo) for p in PLAYERS}
    trainer = Trainer(out, env, controller, learners, cfg.budget, cfg.seed, None,
                      "fictitious play: C1 + R2, obstacle field", collector=cfg.collector, logger=cfg.logger)

    def snapshot(phase: str):
        return lambda: save_networks(controller, out / "snapshots" / phase)

    trainer.phase("evaluation", None, fp.eval_frames, on_end=snapshot("evaluation"))
    values = [phase_value(trainer.phase_rows("evaluation"))]
    player = fp.first_player
    rounds = []
    converged = False
    for i in range(1, fp.max_rounds + 1):
        k, name = PLAYERS.index(player), f"{player[0]}{i}"
        record = trainer.phase(name, player, fp.phase_budget_frames[k],
                               reward_settled(fp.phase_epsilon[k], fp.phase_patience), on_end=snapshot(name))
        values.append(phase_value(trainer.phase_rows(name)))
        rounds.append({"round": i, "player": player, "frames": record["frames"], "value": values[-1][0],
                       "value_sem": values[-1][1]})
        player = "C1" if player == "R2" else "R2"
        converged = values_settled(values[-2], values[-1], fp.epsilon)
        if converged:
            break
    trainer.close()
    save_networks(controller, out)
    summary = {"V": [v for v, _ in values], "V_sem": [e for _, e in values],
               "rounds": rounds, "converged": converged, "frames": trainer.state.frames}
    write_text_atomic(json.dumps(summary, indent=2), out / "fictitious_play.json")
    return out


@stage("single_player", "train")
def single_player(cfg: Config, env_cfg: EnvConfig, run_dir: Path) -> Path:
    """C1 alone keeps training in the obstacle field for as many steps as fictitious play took."""
    return _single_player(cfg, env_cfg, run_dir, "single_player", _controller(cfg, "ppoc_cpg", env_cfg))


@stage("single_player_damped", "train")
def single_player_damped(cfg: Config, env_cfg: EnvConfig, run_dir: Path) -> Path:
    """The same single player, but trained (and evaluated) through the mixer with R2 held at u2 = 0.5: it gets
    the mixer's damping of triggered steps and the same training steps as the pair, so the pair's gain over it
    is what R2's learning adds."""
    pair = _controller(cfg, "contact_aware", env_cfg)
    controller = Controller(pair.name, hold_r2_neutral(pair), {"c1": pair["c1"]})
    return _single_player(cfg, env_cfg, run_dir, "single_player_damped", controller)


def _single_player(cfg: Config, env_cfg: EnvConfig, run_dir: Path, stage: str, controller: Controller) -> Path:
    out = run_dir / stage
    fp = cfg.algo.fp
    summary = run_dir / "fictitious_play" / "fictitious_play.json"
    total = json.loads(summary.read_text())["frames"] if summary.exists() else \
        fp.eval_frames + fp.max_rounds * max(fp.phase_budget_frames)
    load_networks(controller, run_dir / "pretrain", ["c1"])
    env = make_env(env_cfg, cfg.budget.num_envs, cfg.seed, policy=controller.policy)
    trainer = Trainer(out, env, controller, {"C1": make_learner(controller, "C1", cfg.algo.ppo)}, cfg.budget,
                      cfg.seed, None, f"{stage.replace('_', ' ')}: C1 alone, obstacle field", collector=cfg.collector,
                      logger=cfg.logger)
    trainer.phase("evaluation", None, fp.eval_frames)
    trainer.phase("C-single", "C1", max(total - fp.eval_frames, cfg.budget.frames_per_batch))
    trainer.close()
    save_networks(controller, out)
    return out
