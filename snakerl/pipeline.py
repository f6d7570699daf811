"""Stage dispatch: what ``experiments/train.py stage=...`` runs; ``pipeline`` runs them all in order."""

from __future__ import annotations

from pathlib import Path

from snakerl.config import Config, EnvConfig
from snakerl.training import stages

PIPELINE = ("pretrain", "vanilla", "fictitious_play", "single_player", "evaluate")
SCENARIO_OF = {"pretrain": "free", "vanilla": "free", "fictitious_play": "train", "single_player": "train",
               "single_player_damped": "train",
               "evaluate": "test"}


def run_stage(cfg: Config, envs: dict[str, EnvConfig], run_dir: Path) -> None:
    names = PIPELINE if cfg.stage == "pipeline" else (cfg.stage,)
    for name in names:
        env_cfg = envs[SCENARIO_OF[name]]
        if name == "evaluate":
            from snakerl.evaluation.plots import make_figures
            from snakerl.evaluation.runner import evaluate_run

            metrics = evaluate_run(cfg, env_cfg, run_dir)
            make_figures(run_dir, cfg, env_cfg, r2_responses=metrics["r2_response_by_run"])
        else:
            getattr(stages, name)(cfg, env_cfg, run_dir)
