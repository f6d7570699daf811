"""Train snakerl controllers: one stage, or (stage=pipeline, the default) the whole paper pipeline.

    python experiments/train.py                           # pretrain, vanilla, fictitious play, single player, evaluate
    python experiments/train.py stage=pretrain budget=smoke run_dir=runs/x
    python experiments/train.py -m seed=0,1,2             # a sweep (Hydra multirun)

Each stage runs in the scenario of its role (``scenarios.free``: pretrain, vanilla; ``scenarios.train``:
fictitious play, the single players, ``stage=train``; ``scenarios.test``: evaluation) with the command line's
env.* overrides applied to all of them. The run directory is locked while the run uses it, and a resume must
use the settings recorded in its run.json (or resume=force). ``stage=train`` may train a controller alone into a
run whose other stages used another: its controller settings are recorded in ``train_<name>/controller.json``.
"""

from __future__ import annotations

import logging

from snakerl.cli import entry, env_chosen, hydra_dir, run_dir, scenario_envs
from snakerl.config import ConfigError
from snakerl.pipeline import check, run_stage
from snakerl.training.rundir import claim, settings

log = logging.getLogger(__name__)


@entry
def main(cfg, raw):
    if env_chosen():
        raise ConfigError("env=... is invalid for train.py: each stage runs in its role's scenario; allowed "
                          "scenarios.free=NAME, scenarios.train=NAME, scenarios.test=NAME (YAMLs under configs/env/)")
    envs = scenario_envs(cfg)
    check(cfg, envs)
    path = run_dir(cfg)
    log.info("run directory: %s (Hydra's config and this log: %s)", path.resolve(), hydra_dir())
    own_stage = f"train_{cfg.controller.name}" if cfg.stage == "train" else None  # keeps its controller's settings
    with claim(path, settings(raw, envs), force=cfg.resume == "force", own_stage=own_stage):
        run_stage(cfg, envs, path)
    log.info("done: %s", path.resolve())


if __name__ == "__main__":
    main()
