"""Stage dispatch: what ``experiments/train.py stage=...`` runs; ``pipeline`` runs the paper's stages in order."""

from __future__ import annotations

from pathlib import Path

from snakerl.config import Config, ConfigError, EnvConfig
from snakerl.controllers import spec_of
from snakerl.training.stages import STAGES

PIPELINE = ("pretrain", "vanilla", "fictitious_play", "single_player", "evaluate")


def stage_names(cfg: Config) -> tuple[str, ...]:
    return PIPELINE if cfg.stage == "pipeline" else (cfg.stage,)


def check(cfg: Config) -> None:
    """Every name the run will look up (its stages, its controller), checked before anything is written."""
    for name in stage_names(cfg):
        if name != "evaluate" and name not in STAGES:
            raise ConfigError(f"stage={cfg.stage!r} is invalid: allowed pipeline|evaluate|{'|'.join(STAGES)}")
    spec_of(cfg.controller)


def run_stage(cfg: Config, envs: dict[str, EnvConfig], run_dir: Path) -> None:
    for name in stage_names(cfg):
        if name == "evaluate":
            from snakerl.evaluation.plots import make_figures
            from snakerl.evaluation.runner import evaluate_run

            metrics = evaluate_run(cfg, envs["test"], run_dir)
            make_figures(run_dir, cfg, envs["test"], r2_responses=metrics["r2_response_by_run"])
        else:
            entry = STAGES[name]
            entry.run(cfg, envs[entry.role], run_dir)
