"""The training stages, each in its own directory under the run directory.

- ``pretrain``: C1 alone (PPOC-CPG) in the obstacle-free scenario, with a curriculum over the accepting radius.
- ``vanilla``: the vanilla PPO baseline, same scenario, same budget, chamber commands without a CPG.
- ``fictitious_play``: Algorithm 1 in the obstacle field, from the pretrained C1 and a random R2.
- ``single_player``: the Fig. 8 baseline, C1 alone continuing to train in the obstacle field for as many
  steps as fictitious play used.
- ``single_player_damped`` (not in the pipeline; an ablation): the same, through the mixer with R2 held at
  u2 = 0.5, so that it shares the pair's damping of triggered steps.
Each stage ends by writing its final networks (``c1.pt``, ``r2.pt``, ``vanilla.pt``) beside its checkpoint.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import torch

from snakerl import make_env
from snakerl.config import PLAYERS, Config, ConfigError, EnvConfig
from snakerl.policies import Controller, acting_policy, build_controller, hold_r2_neutral
from snakerl.training.checkpoint import CheckpointError, load, load_into, save_atomic, write_text_atomic
from snakerl.training.learners import make_learner
from snakerl.training.loop import Trainer, phase_value

FINAL_FILES = {"c1": "c1.pt", "r2_actor": "r2.pt", "r2_critic": "r2.pt", "vanilla_actor": "vanilla.pt",
               "vanilla_critic": "vanilla.pt"}


def save_networks(controller: Controller, stage_dir: Path) -> None:
    """Write the controller's final networks, grouped by player, as small state-dict files."""
    files: dict[str, dict] = {}
    for name, net in controller.networks.items():
        files.setdefault(FINAL_FILES[name], {})[name] = net.state_dict()
    for file, state in files.items():
        save_atomic(state, stage_dir / file)


def load_networks(controller: Controller, stage_dir: Path, names: list[str]) -> None:
    for name in names:
        path = stage_dir / FINAL_FILES[name]
        if not path.exists():
            raise ConfigError(f"run_dir has no {path}: run the stage that writes it first (stage=pretrain etc.)")
        state = load(path)
        if not isinstance(state, dict) or name not in state:
            raise CheckpointError(f"{path} holds no {name!r} state dict; allowed a networks file written by snakerl")
        load_into(controller.networks[name], state[name], path)


def _controller(cfg: Config, name: str, env_cfg: EnvConfig) -> Controller:
    """The stage's controller, its initial weights drawn from the run's seed."""
    torch.manual_seed(cfg.seed)
    return build_controller(replace(cfg.controller, name=name), env_cfg)


def pretrain(cfg: Config, env_cfg: EnvConfig, run_dir: Path) -> Path:
    out = run_dir / "pretrain"
    controller = _controller(cfg, "ppoc_cpg", env_cfg)
    env = make_env(env_cfg, cfg.budget.num_envs, cfg.seed)
    trainer = Trainer(out, env, controller, {"C1": make_learner(controller, "C1", cfg.algo.ppo)}, cfg.budget,
                      cfg.seed, cfg.algo.curriculum_success, "pretrain: PPOC-CPG, obstacle-free",
                      collector=cfg.collector)
    trainer.phase("pretrain", "C1", cfg.budget.pretrain_frames)
    save_networks(controller, out)
    return out


def vanilla(cfg: Config, env_cfg: EnvConfig, run_dir: Path) -> Path:
    out = run_dir / "vanilla"
    env_cfg = replace(env_cfg, actuation="direct")
    controller = _controller(cfg, "vanilla_ppo", env_cfg)
    env = make_env(env_cfg, cfg.budget.num_envs, cfg.seed)
    trainer = Trainer(out, env, controller, {"vanilla": make_learner(controller, "vanilla", cfg.algo.ppo)},
                      cfg.budget, cfg.seed, cfg.algo.curriculum_success, "vanilla PPO, obstacle-free",
                      collector=cfg.collector)
    trainer.phase("vanilla", "vanilla", cfg.budget.vanilla_frames)
    save_networks(controller, out)
    return out


def reward_settled(epsilon: float, patience: int):
    """A phase's stop rule: the episode-reward change stayed below epsilon for ``patience`` iterations."""

    def stop(rows: list[dict]) -> bool:
        if len(rows) <= patience:
            return False
        rewards = [r["episode_reward"] for r in rows[-patience - 1:]]
        return all(abs(b - a) < epsilon for a, b in zip(rewards, rewards[1:]))

    return stop


def values_settled(before: tuple[float, float], after: tuple[float, float], epsilon: float, rule: str) -> bool:
    """Algorithm 1's stop test on two (value, standard error) pairs: ``point``, |V^i - V^{i-1}| <= epsilon;
    ``interval``, the change's 95% interval (normal, independent errors) lies inside [-epsilon, epsilon], so
    that noise alone does not end the game (an unknown error never does)."""
    change = abs(after[0] - before[0])
    if rule == "point":
        return change <= epsilon
    half_width = 1.96 * math.hypot(before[1], after[1])
    return bool(change + half_width <= epsilon)


def fictitious_play(cfg: Config, env_cfg: EnvConfig, run_dir: Path) -> Path:
    """Algorithm 1: V^0 from the frozen pair, then alternate best responses until V settles or N rounds."""
    out = run_dir / "fictitious_play"
    fp = cfg.algo.fp
    controller = _controller(cfg, "contact_aware", env_cfg)
    load_networks(controller, run_dir / "pretrain", ["c1"])  # pi_1^0; R2 starts random (pi_2^0)
    env = make_env(env_cfg, cfg.budget.num_envs, cfg.seed)
    learners = {p: make_learner(controller, p, cfg.algo.ppo) for p in ("R2", "C1")}
    trainer = Trainer(out, env, controller, learners, cfg.budget, cfg.seed, None,
                      "fictitious play: C1 + R2, obstacle field", collector=cfg.collector)
    warmup = ("R2", "C1") if fp.critic_warmup else ()
    deterministic = frozenset(p for p, acts in zip(PLAYERS, fp.frozen_player) if acts == "deterministic")

    def snapshot(phase: str):
        return lambda: save_networks(controller, out / "snapshots" / phase)

    trainer.phase("evaluation", None, fp.eval_frames, critics=warmup,
                  policy=acting_policy(controller, None, deterministic), on_end=snapshot("evaluation"))
    values = [phase_value(trainer.phase_rows("evaluation"))]
    player = fp.first_player
    rounds = []
    converged = False
    for i in range(1, fp.max_rounds + 1):
        k, name = PLAYERS.index(player), f"{player[0]}{i}"
        record = trainer.phase(name, player, fp.phase_budget_frames[k],
                               reward_settled(fp.phase_epsilon[k], fp.phase_patience),
                               policy=acting_policy(controller, player, deterministic), on_end=snapshot(name))
        values.append(phase_value(trainer.phase_rows(name)))
        rounds.append({"round": i, "player": player, "frames": record["frames"], "value": values[-1][0],
                       "value_sem": values[-1][1]})
        player = "C1" if player == "R2" else "R2"
        converged = values_settled(values[-2], values[-1], fp.epsilon, fp.stop_rule)
        if converged:
            break
    save_networks(controller, out)
    summary = {"V": [v for v, _ in values], "V_sem": [e for _, e in values], "stop_rule": fp.stop_rule,
               "rounds": rounds, "converged": converged, "frames": trainer.state.frames}
    write_text_atomic(json.dumps(summary, indent=2), out / "fictitious_play.json")
    return out


def single_player(cfg: Config, env_cfg: EnvConfig, run_dir: Path) -> Path:
    """C1 alone keeps training in the obstacle field for as many steps as fictitious play took."""
    return _single_player(cfg, env_cfg, run_dir, "single_player", _controller(cfg, "ppoc_cpg", env_cfg))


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
    env = make_env(env_cfg, cfg.budget.num_envs, cfg.seed)
    trainer = Trainer(out, env, controller, {"C1": make_learner(controller, "C1", cfg.algo.ppo)}, cfg.budget,
                      cfg.seed, None, f"{stage.replace('_', ' ')}: C1 alone, obstacle field", collector=cfg.collector)
    trainer.phase("evaluation", None, fp.eval_frames, critics=("C1",) if fp.critic_warmup else ())
    trainer.phase("C-single", "C1", max(total - fp.eval_frames, cfg.budget.frames_per_batch))
    save_networks(controller, out)
    return out
