"""Stage dispatch: what ``experiments/train.py stage=...`` runs; ``pipeline`` runs the paper's stages in order."""

from __future__ import annotations

import logging
import time
from pathlib import Path

from snakerl.arenas import obstacle_count
from snakerl.config import Config, ConfigError, EnvConfig
from snakerl.controllers import spec_of
from snakerl.training.stages import STAGES

PIPELINE = ("pretrain", "vanilla", "fictitious_play", "single_player", "evaluate")
log = logging.getLogger(__name__)


def stage_names(cfg: Config) -> tuple[str, ...]:
    return PIPELINE if cfg.stage == "pipeline" else (cfg.stage,)


def check(cfg: Config, envs: dict[str, EnvConfig]) -> None:
    """Every name the run will look up (its stages, its controller, each role's obstacle layout), checked before
    anything is written."""
    for name in stage_names(cfg):
        if name != "evaluate" and name not in STAGES:
            raise ConfigError(f"stage={cfg.stage!r} is invalid: allowed pipeline|evaluate|{'|'.join(STAGES)}")
    spec_of(cfg.controller)
    for env_cfg in envs.values():
        obstacle_count(env_cfg.obstacles)


def run_stage(cfg: Config, envs: dict[str, EnvConfig], run_dir: Path) -> None:
    """Run the stages in order, logging each one's start, end and output."""
    names = stage_names(cfg)
    for i, name in enumerate(names, 1):
        env_cfg = envs["test" if name == "evaluate" else STAGES[name].role]
        log.info("stage %d of %d: %s (%s scenario) starts", i, len(names), name, env_cfg.scenario)
        start = time.monotonic()
        if name == "evaluate":
            from snakerl.evaluation.plots import make_figures
            from snakerl.evaluation.runner import evaluate_run

            metrics = evaluate_run(cfg, env_cfg, run_dir)
            make_figures(run_dir, cfg, env_cfg, r2_responses=metrics["r2_response_by_run"])
            out = run_dir
        else:
            out = STAGES[name].run(cfg, env_cfg, run_dir)
        log.info("stage %s ended after %.0f s: %s", name, time.monotonic() - start, out)
