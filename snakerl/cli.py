"""Shared plumbing of the Hydra entry points in experiments/.

``entry`` wraps a task function in ``hydra.main`` over ``configs/`` and turns a bad setting into one line on
stderr and exit code 2 instead of a traceback. Hydra itself reports type errors and unknown group options
(``seed=abc``, ``env=nowhere``) before the task runs, naming the key, without a traceback.
"""

from __future__ import annotations

import functools
import os
import sys
from pathlib import Path
from typing import Callable

import hydra
import torch
from omegaconf import DictConfig
from omegaconf.errors import OmegaConfBaseException

from snakerl.config import Config, ConfigError, to_object

CONFIG_DIR = str(Path(__file__).resolve().parent.parent / "configs")


def entry(task: Callable[[Config, DictConfig], object]) -> Callable[[], object]:
    """Decorate ``task(cfg_objects, raw_cfg)`` as a Hydra main reading configs/config.yaml."""

    @functools.wraps(task)
    def wrapped(raw: DictConfig):
        os.environ.setdefault("RERUN_ANALYTICS", "0")
        # The networks are small and MuJoCo has its own threads: torch's intra-op threads only spin against
        # them (measured: a PPO update 20x slower with 2 torch threads beside a second run on 2 cores).
        torch.set_num_threads(1)
        try:
            cfg = to_object(raw)
        except (ConfigError, OmegaConfBaseException) as err:
            fail(err)
        try:
            return task(cfg, raw)
        except ConfigError as err:
            fail(err)

    return hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="config")(wrapped)


def fail(err: Exception) -> None:
    message = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
    print(f"error: {message}", file=sys.stderr)
    sys.exit(2)


def scenario_envs() -> dict:
    """EnvConfig of every scenario (free, train, test), each with this run's ``env.*`` overrides applied.

    Uses Hydra's compose API inside the running app, so a sweep's env overrides reach every stage.
    """
    from hydra import compose
    from hydra.core.hydra_config import HydraConfig

    from snakerl.config import SCENARIOS

    overrides = [o for o in HydraConfig.get().overrides.task if o.lstrip("+~").startswith("env.")]
    return {name: to_object(compose("config", overrides=[f"env={name}", *overrides])).env for name in SCENARIOS}


def env_chosen() -> bool:
    """Whether the command line chose the scenario (``env=...``) rather than leaving the default."""
    from hydra.core.hydra_config import HydraConfig

    return any(o.partition("=")[0].lstrip("+~") == "env" for o in HydraConfig.get().overrides.task)


def run_dir(cfg: Config) -> Path:
    """The run directory: ``run_dir`` if set, else Hydra's output directory."""
    if cfg.run_dir:
        path = Path(cfg.run_dir)
    else:
        from hydra.core.hydra_config import HydraConfig

        path = Path(HydraConfig.get().runtime.output_dir)
    path.mkdir(parents=True, exist_ok=True)
    return path
