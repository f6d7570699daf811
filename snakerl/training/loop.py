"""Phases of training on torchrl's Collector, with checkpoints that make a killed run resume exactly.

A run is a sequence of named phases (pretraining is one; fictitious play is an evaluation phase followed by
R- and C-phases). A phase runs in segments of ``budget.checkpoint_every`` iterations; every segment starts a
fresh Collector on an env reseeded from (seed, iteration), and ends with an atomic checkpoint of the
networks, the optimisers, torch's RNG and the run's counters and history. Because segments start from a
known state, a run killed at any moment and started again with the same run directory redoes at most one
segment and ends exactly where an uninterrupted run ends. A non-finite loss term or weight, or physics that
diverges on most of a batch's steps, stops the run (:class:`RunStopped`) before the segment's checkpoint, so the
last good checkpoint stays as it is.
"""

from __future__ import annotations

import functools
import json
import math
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from tensordict import TensorDictBase
from tqdm import tqdm

from snakerl.config import BudgetConfig, CollectorConfig, LoggerConfig
from snakerl.env.snake_env import SnakeEnv
from snakerl.machine import fingerprint
from snakerl.controllers import Controller
from snakerl.training.checkpoint import CheckpointError, load, load_into, save_atomic, write_text_atomic
from snakerl.training.collectors import EPISODE_LENGTH, EPISODE_RETURN, make_collector
from snakerl.training.curves import Curves
from snakerl.training.learners import Learner

CHECKPOINT = "checkpoint.pt"
CURRICULUM_WINDOW = 10  # iterations
CURRICULUM_TASKS = 128  # tasks ended over the window: slow snakes end few tasks and must not pass
MAX_DIVERGED_FRACTION = 0.5  # of a batch's snake steps: above it the batch teaches nothing but resets


def _rate(value: float) -> str:
    """A rate for a progress bar: "-" where no task ended in the batch (nan)."""
    return "-" if math.isnan(value) else f"{value:.2f}"


class RunStopped(RuntimeError):
    """Training cannot go on (non-finite loss or weights, diverging physics); the last good checkpoint is kept."""


BATCH_COLUMNS = ("reward_mean", "episode_reward", "success_rate", "tasks_ended", "task_length_s", "jam_fraction",
                 "event_fraction", "speed", EPISODE_RETURN, EPISODE_LENGTH)  # batch_metrics's, options aside
TRAINER_COLUMNS = ("phase", "iteration", "frames", "level", "divergences")  # what the trainer adds to each row


def option_columns(n_options: int) -> list[str]:
    return [f"option_usage/{k}" for k in range(n_options)] + (["option_switch_rate"] if n_options else [])


def batch_metrics(batch: TensorDictBase, episode_steps: int, control_dt: float, n_options: int = 0
                  ) -> dict[str, float]:
    """What one collected batch says about the policy (rates over the tasks that ended in it).

    ``episode_reward`` estimates an episode's reward from every step of the batch, so each batch has one: it is
    what the stop rules and the phase values read. ``episode_return`` and ``episode_length`` are the measured
    means over the episodes that ended in the batch (collected under collectors.with_episode_stats), absent where
    none did: at ``env.episode_steps`` 1000 and the paper's budget, an episode ends in one batch of eight.
    A batch with options (C1's) reports the usage of each of ``n_options`` (default: up to the largest chosen)."""
    nxt = batch.get("next")
    reward = nxt.get("reward")
    goals = int(nxt.get("goal_reached").sum())
    failures = int((nxt.get("failure") > 0).sum())
    ended = goals + failures
    steps = reward.numel()
    out = {
        "reward_mean": float(reward.mean()),
        "episode_reward": float(reward.mean()) * episode_steps,
        "success_rate": goals / ended if ended else math.nan,
        "tasks_ended": float(ended),
        "task_length_s": steps * control_dt / ended if ended else math.nan,
        "jam_fraction": float(nxt.get("jammed").float().mean()),
        "event_fraction": float(nxt.get("event").float().mean()),
        "speed": float(nxt.get("velocity").norm(dim=-1).mean()),
    }
    episode_end = nxt.get("done")
    if EPISODE_RETURN in nxt.keys() and episode_end.any():
        out[EPISODE_RETURN] = float(nxt.get(EPISODE_RETURN)[episode_end].mean())
        out[EPISODE_LENGTH] = float(nxt.get(EPISODE_LENGTH)[episode_end].float().mean())
    if "option" in batch.keys():
        options = batch.get("option").flatten()
        for k in range(n_options or int(options.max()) + 1):
            out[f"option_usage/{k}"] = float((options == k).float().mean())
        out["option_switch_rate"] = float(batch.get("option_switched").float().mean())
    return out


@functools.cache
def git_commit() -> str:
    """The commit of the code this process runs, read once, when its first stage starts (a pipeline's later stages
    run the code loaded then, whatever the checkout has become); "+uncommitted" when tracked files outside
    results/ (which other runs may be writing) differ from it."""
    here = Path(__file__).parent
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10, cwd=here)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", ":(top)",
                                ":(top,exclude)results"], capture_output=True, text=True, timeout=10,
                               cwd=here).stdout.strip()
        return out.stdout.strip() + ("+uncommitted" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return ""


def write_run_info(run_dir: Path, seed: int, state: "RunState") -> None:
    """run.json: the command, seed, git commit(s), machine(s), wall time and env steps behind the files beside it."""
    info = {"command": " ".join(["python", *sys.argv]), "seed": seed, "git_commits": state.commits,
            "machines": state.machines,
            "wall_time_s": round(state.wall_s, 1), "env_steps": state.frames, "iterations": state.iteration,
            "env_steps_per_s": round(state.frames / state.wall_s, 1) if state.wall_s else None}
    write_text_atomic(json.dumps(info, indent=2) + "\n", run_dir / "run.json")


VALUE_BATCHES = 3  # a phase's value V: the mean episode reward of its last VALUE_BATCHES batches


def phase_value(rows: list[dict]) -> tuple[float, float]:
    """A phase's value and its standard error, from the episode rewards of its last ``VALUE_BATCHES`` rows
    (batches in which no episode ended are skipped); the error is nan with fewer than two."""
    rewards = np.array([r["episode_reward"] for r in rows[-VALUE_BATCHES:]], dtype=float)
    rewards = rewards[np.isfinite(rewards)]
    sem = float(rewards.std(ddof=1) / np.sqrt(len(rewards))) if len(rewards) > 1 else math.nan
    return (float(rewards.mean()) if len(rewards) else math.nan), sem


@dataclass
class RunState:
    """Everything besides the networks that a resumed run needs."""

    iteration: int = 0
    frames: int = 0
    level: int = 0
    wall_s: float = 0.0  # training wall time summed over every (resumed) process
    commits: list[str] = field(default_factory=list)  # code of each process that worked on the run
    machines: list[dict] = field(default_factory=list)  # snakerl.machine.fingerprint() of each, where it differs
    history: list[dict] = field(default_factory=list)
    phases: dict[str, dict] = field(default_factory=dict)  # name -> {"frames", "done", "value"}


class Trainer:
    """Runs named phases of one controller on one env, checkpointing into ``run_dir``."""

    def __init__(self, run_dir: Path, env: SnakeEnv, controller: Controller, learners: dict[str, Learner],
                 budget: BudgetConfig, seed: int, curriculum_success: float | None = None, title: str = "",
                 collector: CollectorConfig | None = None, logger: LoggerConfig | None = None):
        self.run_dir = Path(run_dir)
        self.env = env
        self.controller = controller
        self.learners = learners
        self.budget = budget
        self.seed = seed
        self.curriculum_success = curriculum_success
        self.title = title or self.run_dir.name
        self.collector = collector  # None: the local torchrl Collector
        self.state = RunState(level=int(env.task.level[0]))
        self._divergences = env.divergence_count
        torch.manual_seed(seed)
        path = self.run_dir / CHECKPOINT
        saved_logger = self._restore(path) if path.exists() else None
        self.n_options = max((getattr(net, "n_options", 0) for net in controller.networks.values()), default=0)
        columns = [*BATCH_COLUMNS, *option_columns(self.n_options), *TRAINER_COLUMNS,
                   *(column for learner in learners.values() for column in learner.columns)]
        self.curves = Curves(self.run_dir, self.title, logger or LoggerConfig(), columns, self.state.history,
                             self.state.frames, saved_logger)
        commit = git_commit()
        if commit not in self.state.commits:
            self.state.commits.append(commit)
        if fingerprint() not in self.state.machines:
            self.state.machines.append(fingerprint())

    # ------------------------------------------------------------------ checkpoints
    def _restore(self, path: Path) -> dict | None:
        """Restore the checkpoint at ``path``; returns the logger state it holds (None: none, or an older one)."""
        ckpt = load(path)
        try:
            for name, net in self.controller.networks.items():
                load_into(net, ckpt["networks"][name], path)
            for name, learner in self.learners.items():
                learner.load_state_dict(ckpt["learners"][name])
            torch.set_rng_state(ckpt["torch_rng"])
            self.state = RunState(**ckpt["state"])
            return ckpt.get("logger")
        except CheckpointError:
            raise
        except (KeyError, TypeError, ValueError, RuntimeError) as err:
            raise CheckpointError(f"{path} is not a checkpoint of this stage ({type(err).__name__}: {err}); allowed "
                                  f"a checkpoint.pt written by this stage of snakerl") from None

    def checkpoint(self) -> None:
        ckpt = {
            "networks": {k: v.state_dict() for k, v in self.controller.networks.items()},
            "learners": {k: v.state_dict() for k, v in self.learners.items()},
            "torch_rng": torch.get_rng_state(),
            "state": self.state.__dict__,
            "controller": self.controller.name,
            "logger": self.curves.state(),
        }
        save_atomic(ckpt, self.run_dir / CHECKPOINT)
        self.curves.draw(self.state.history)
        write_run_info(self.run_dir, self.seed, self.state)

    def close(self) -> None:
        """Draw the stage's curves and close the logger (a W&B run ends here, so the next stage's can start)."""
        self.curves.draw(self.state.history, final=True)
        self.curves.close()

    # ------------------------------------------------------------------ phases
    def phase_rows(self, name: str) -> list[dict]:
        """The history rows (one per batch) of phase ``name``."""
        return [r for r in self.state.history if r["phase"] == name]

    def phase(self, name: str, learner: str | None, max_frames: int,
              stop: Callable[[list[dict]], bool] | None = None,
              on_end: Callable[[], None] | None = None) -> dict:
        """Run (or finish, after a resume) phase ``name``; returns its record {"frames", "done", "value"}.

        ``learner`` names the player that learns (None: every player frozen); the collector runs the controller's
        policy.
        ``on_end`` runs when the phase ends in this call, before the checkpoint that records its end: never for
        a phase a resume finds finished, whose networks are long gone from the controller."""
        record = self.state.phases.setdefault(name, {"frames": 0, "done": False, "value": math.nan})
        if record["done"] and record.get("ended_by") == "budget" and record["frames"] < max_frames:
            record["done"] = False  # its budget was extended on purpose (resume=force): the phase goes on
        if record["done"]:
            return record
        active = self.learners[learner] if learner else None
        self._freeze_all_but(active.params if active else [])
        fpb = self.budget.frames_per_batch
        bar = tqdm(total=max_frames, initial=record["frames"], desc=f"{self.title}:{name}", unit="step",
                   dynamic_ncols=True, mininterval=2.0)
        while not record["done"]:
            iters = min(self.budget.checkpoint_every, math.ceil((max_frames - record["frames"]) / fpb))
            segment_seed = self.seed * 1_000_003 + self.state.iteration
            self.env.set_seed(segment_seed)
            self.env.set_level(self.state.level)
            self._clock = time.monotonic()
            collector = make_collector(self.collector, self.env,
                                       self.controller.policy, fpb, iters * fpb,
                                       segment_seed)
            for batch in collector:
                row = self._iteration(name, batch, active)
                record["frames"] += batch.numel()
                bar.update(batch.numel())
                bar.set_postfix(reward=f"{row['episode_reward']:.2f}", success=_rate(row["success_rate"]),
                                level=self.state.level)
                phase_rows = self.phase_rows(name)
                record["value"] = phase_value(phase_rows)[0]
                if record["frames"] >= max_frames or (stop is not None and stop(phase_rows)):
                    record["done"] = True
                    record["ended_by"] = "budget" if record["frames"] >= max_frames else "stop rule"
                    break
            collector.shutdown()
            if record["done"] and on_end is not None:
                on_end()
            self.checkpoint()
        bar.close()
        return record

    def _iteration(self, phase: str, batch: TensorDictBase, learner: Learner | None) -> dict:
        cfg = self.env.cfg
        row = batch_metrics(batch, cfg.episode_steps, cfg.control_dt, self.n_options)
        self._check_physics(phase, batch.numel())
        if learner is not None:
            row.update(learner.update(batch))
            self._check_finite(phase, row, learner)
        now = time.monotonic()
        self.state.wall_s += now - self._clock
        self._clock = now
        self.state.iteration += 1
        self.state.frames += batch.numel()
        row.update(phase=phase, iteration=self.state.iteration, frames=self.state.frames, level=self.state.level,
                   divergences=self.env.divergence_count)
        self.state.history.append(row)
        self.curves.add(self.state.history)
        self._curriculum(row)
        return row

    def _check_physics(self, phase: str, steps: int) -> None:
        diverged, self._divergences = self.env.divergence_count - self._divergences, self.env.divergence_count
        if diverged > MAX_DIVERGED_FRACTION * steps:
            raise RunStopped(f"{phase} iteration {self.state.iteration + 1}: {diverged} of {steps} snake steps "
                             "diverged; allowed settings that keep the physics stable (env.robot.pneumatics.max_torque,"
                             " env.physics_dt, env.robot.*)")

    def _check_finite(self, phase: str, row: dict, learner: Learner) -> None:
        """Stop before a non-finite update reaches a checkpoint: the last good one stays as it is."""
        bad = [k for k, v in row.items() if k.startswith(f"{learner.name}/") and not math.isfinite(v)]
        if not bad and all(torch.isfinite(p).all() for p in learner.params):
            return
        what = f"loss term {bad[0]}" if bad else "weights (a non-finite gradient)"
        raise RunStopped(f"{phase} iteration {self.state.iteration + 1}: non-finite {what}; the run stops and keeps "
                         f"its last good checkpoint {self.run_dir / CHECKPOINT}")

    def _curriculum(self, row: dict) -> None:
        """Move to the next, smaller accepting radius once the success rate over the last iterations at this
        level (at least CURRICULUM_TASKS tasks) clears the bar."""
        if self.curriculum_success is None or self.state.level >= len(self.env.radii) - 1:
            return
        rows = []
        for r in reversed(self.state.history):
            if r["level"] != self.state.level or len(rows) == CURRICULUM_WINDOW:
                break
            rows.append(r)
        ended = sum(r["tasks_ended"] for r in rows)
        goals = sum(r["success_rate"] * r["tasks_ended"] for r in rows if r["tasks_ended"])
        if ended >= CURRICULUM_TASKS and goals / ended >= self.curriculum_success:
            self.state.level += 1
            self.env.set_level(self.state.level)

    def _freeze_all_but(self, params: list) -> None:
        learning = {id(p) for p in params}
        for net in self.controller.networks.values():
            for p in net.parameters():
                p.requires_grad_(id(p) in learning)
