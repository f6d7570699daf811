"""Shared plumbing of the Hydra entry points in experiments/.

``entry`` wraps a task function in ``hydra.main`` over ``configs/`` and turns a bad setting into one line on
stderr and exit code 2 instead of a traceback: the checks of snakerl.config, a file that cannot be loaded,
and Hydra's own composition errors (``seed=abc``, ``env=nowhere``, ``foo=1``), which Hydra would otherwise
report over several lines with exit code 1. A run that has to stop (non-finite loss, diverging physics) ends
with one line and exit code 1.
"""

from __future__ import annotations

import functools
import json
import os
import re
import sys
from pathlib import Path
from typing import Callable

import hydra
import torch
from hydra.errors import HydraException
from omegaconf import DictConfig
from omegaconf.errors import OmegaConfBaseException

from snakerl import CONFIG_DIR
from snakerl.config import Config, ConfigError, to_object
from snakerl.training.checkpoint import write_text_atomic
from snakerl.training.loop import RunStopped



def entry(task: Callable[[Config, DictConfig], object]) -> Callable[[], object]:
    """Decorate ``task(cfg_objects, raw_cfg)`` as a Hydra main reading configs/config.yaml."""

    @functools.wraps(task)
    def wrapped(raw: DictConfig):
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
        except (HydraException, OmegaConfBaseException) as err:  # a compose inside the task (a scenario role)
            fail(ConfigError(hydra_message(err)))
        except RunStopped as err:
            fail(err, code=1)

    main = hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="config")(wrapped)

    @functools.wraps(task)
    def run():
        asked = os.environ.get("HYDRA_FULL_ERROR")
        user_wants_traceback = asked == "1"  # as Hydra reads it: only "1" turns full tracebacks on
        os.environ["HYDRA_FULL_ERROR"] = "1"  # Hydra raises its errors instead of printing them over many lines
        try:
            return main()
        except (HydraException, OmegaConfBaseException, OSError) as err:
            if user_wants_traceback:
                raise
            fail(ConfigError(hydra_message(err)))
        finally:
            if asked is None:
                del os.environ["HYDRA_FULL_ERROR"]
            else:
                os.environ["HYDRA_FULL_ERROR"] = asked

    return run


def hydra_message(err: Exception) -> str:
    """One line from a Hydra/OmegaConf error: its first line, its cause's, and what is allowed instead."""
    lines = str(err).strip().splitlines() or [type(err).__name__]
    message = lines[0].rstrip(".")
    if err.__cause__ is not None and str(err.__cause__).strip():
        message += ": " + str(err.__cause__).strip().splitlines()[0]
    converted = re.search(r"(?:converted to|not a valid) (\w+)", message)
    if any(line.startswith("Available options") for line in lines):
        options = [line.strip() for line in lines if line.startswith("\t") and not line.strip().endswith("_schema")
                   and "=" not in line]
        message += "; allowed " + "|".join(options)
    elif converted:
        message += f"; allowed a value of type {converted.group(1).lower()}"
    elif isinstance(err, OSError):
        message += "; allowed a path that can be written"
    else:
        message += "; allowed the keys and value types that `--cfg job` lists, in Hydra's key=value syntax"
    return message


def fail(err: Exception, code: int = 2) -> None:
    message = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
    print(f"error: {message}", file=sys.stderr)
    sys.exit(code)


def scenario_envs(cfg: Config) -> dict:
    """EnvConfig of every scenario role (free, train, test: ``cfg.scenarios``), each with this run's ``env.*``
    overrides applied.

    Uses Hydra's compose API inside the running app, so a sweep's env overrides reach every stage.
    """
    from hydra import compose
    from hydra.core.hydra_config import HydraConfig

    from snakerl.config import ROLES

    overrides = [o for o in HydraConfig.get().overrides.task if o.lstrip("+~").startswith("env.")]
    return {role: to_object(compose("config", overrides=[f"env={getattr(cfg.scenarios, role)}", *overrides])).env
            for role in ROLES}


def env_chosen() -> bool:
    """Whether the command line chose the scenario (``env=...``) rather than leaving the default."""
    from hydra.core.hydra_config import HydraConfig

    return any(o.partition("=")[0].lstrip("+~") == "env" for o in HydraConfig.get().overrides.task)


def hydra_dir() -> Path:
    """Hydra's output directory (``outputs/DATE/TIME/`` or ``hydra.run.dir``): ``.hydra/`` and ``<script>.log``."""
    from hydra.core.hydra_config import HydraConfig

    return Path(HydraConfig.get().runtime.output_dir)


def run_dir(cfg: Config) -> Path:
    """The run directory: ``run_dir`` if set, else Hydra's output directory."""
    return output_dir("run_dir", cfg.run_dir or str(hydra_dir()))


def output_file(name: str, value: str) -> Path:
    """``name=value`` as a file to write: not a directory, in a directory that exists or can be created."""
    path = Path(value)
    if path.is_dir():
        raise ConfigError(f"{name}={value!r} is invalid: it is a directory; allowed a file path")
    ensure_dir(name, str(path.parent), value)
    return path


def output_dir(name: str, value: str) -> Path:
    """``name=value`` as a directory to write into, created now (before any long work) if missing."""
    if Path(value).exists() and not Path(value).is_dir():
        raise ConfigError(f"{name}={value!r} is invalid: it is a file; allowed a directory")
    ensure_dir(name, value, value)
    return Path(value)


def run_and_out(cfg: Config, table: str, stage: str | None = None, sweeps: bool = False) -> tuple[Path, Path]:
    """``run_dir`` checked (an existing run directory, or a sweep's with ``sweeps``, holding ``stage`` where given)
    and ``out`` created for ``table``, before any work."""
    run, kind = Path(cfg.run_dir or ""), "run or sweep directory" if sweeps else "run directory"
    if stage and not (run / stage).is_dir():
        raise ConfigError(f"run_dir={cfg.run_dir!r} is invalid: allowed a {kind} with a {stage} stage")
    if not cfg.run_dir or not run.is_dir():
        raise ConfigError(f"run_dir={cfg.run_dir!r} is invalid: allowed an existing {kind}")
    if not cfg.out:
        raise ConfigError(f"out=None is invalid: allowed a directory for the {table}")
    return run, output_dir("out", cfg.out)


def write_report(out: Path, stem: str, result: dict, lines: list[str]) -> None:
    """A diagnostic's result as ``stem.json`` and its table ``lines`` as ``stem.md`` in ``out`` (both atomic),
    and the table on stdout."""
    write_text_atomic(json.dumps(result, indent=2), out / f"{stem}.json")
    write_text_atomic("\n".join(lines) + "\n", out / f"{stem}.md")
    print((out / f"{stem}.md").read_text())


def ensure_dir(name: str, directory: str, value: str) -> None:
    try:
        Path(directory).mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"{name}={value!r} is invalid ({err.strerror}): allowed a path inside a directory that "
                          "exists or can be created") from None
