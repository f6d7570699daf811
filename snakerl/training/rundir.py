"""One run per run directory, and a resume only with the settings the run was started with.

``claim`` holds an exclusive ``flock`` on ``<run_dir>/run.lock`` for as long as a training process uses the
directory: a second process stops with the holder's pid, while a killed holder's lock dies with it (the
kernel drops it), so a stale lock file never blocks a resume. ``<run_dir>/run.json`` records the resolved
settings of the first start; a later start whose settings differ in a key that changes the result stops and
names the keys, unless ``resume=force``, which goes on and appends the differences to run.json.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import json
import os
import sys
import time
from pathlib import Path
from typing import Iterator

from omegaconf import DictConfig, OmegaConf

from snakerl.config import (AlgoConfig, BudgetConfig, Config, ConfigError, ControllerConfig, EnvConfig)
from snakerl.training.checkpoint import remove_stale_temps, write_text_atomic

LOCK = "run.lock"
RUN_INFO = "run.json"
# A controller trained alone (stage=train) beside a run's others keeps its own settings in its stage directory
# (train_<name>/controller.json); the run's run.json holds the settings the stages share.
OWN_SETTINGS = "controller.json"
# Keys that do not change what training produces: where it runs, how evaluation is sized, what a script writes.
IGNORED = ("run_dir", "stage", "device", "resume", "tests", "out", "steps", "format", "check", "versus", "budget.name",
           "budget.eval_tests", "budget.eval_max_steps")
IGNORED_SUFFIXES = (".num_threads",)  # MuJoCo threads step independent snakes: the same numbers on any count
IGNORED_PREFIXES = ("logger.", "grid.")  # where the training scalars stream; the worlds robustness.py evaluates in
# Settings retired from the core (docs/research_log.md, "Retired from the core"), each with the value today's code
# behaves as: a run recorded at that value resumes, one recorded at another value does not.
RETIRED = {"controller.r2_mirror": False, "controller.r2_inputs": "all", "controller.mixing.mode": "linear",
           "algo.fp.critic_warmup": False, "algo.fp.frozen_player": ["sampling", "sampling"],
           "algo.fp.stop_rule": "interval", "algo.ppo.option_entropy_steps": "all", "env.reward.w_fail": 0.0,
           "env.jam.reading": "gait_mean"}
_ABSENT = object()


def settings(raw: DictConfig, envs: dict) -> dict:
    """The resolved settings of a training run: the root config, its ``env`` replaced by every scenario's
    EnvConfig as the stages build them (``env.free.*``, ``env.train.*``, ``env.test.*``)."""
    resolved = OmegaConf.to_container(raw, resolve=True)
    resolved["env"] = {name: dataclasses.asdict(env) for name, env in envs.items()}
    return resolved


def flatten(tree: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out |= flatten(value, f"{prefix}{key}.")
        else:
            out[f"{prefix}{key}"] = value
    return out


def schema_key(key: str) -> str:
    """``env.<scenario>.x`` -> ``env.x``: the key of the schema field a recorded setting belongs to."""
    parts = key.split(".")
    if parts[0] == "env" and len(parts) > 2 and parts[1] not in {f.name for f in dataclasses.fields(EnvConfig)}:
        return ".".join(["env", *parts[2:]])
    return key


def schema_defaults() -> dict:
    """Every setting's default, flat (env keys as ``env.x``)."""
    root = Config(env=EnvConfig(), controller=ControllerConfig(), algo=AlgoConfig(), budget=BudgetConfig())
    return flatten(dataclasses.asdict(root))


def _tolerated(key: str, old, new, defaults: dict) -> bool:
    """A retired setting recorded at the value today's code keeps, or a new one left at its default."""
    generic = schema_key(key)
    if new is _ABSENT and generic in RETIRED:
        return old == RETIRED[generic]
    return old is _ABSENT and generic in defaults and new == defaults[generic]


def differences(recorded: dict, current: dict) -> dict[str, list]:
    """Dotted key -> [recorded, current] for every result-changing key whose value differs (a retired setting at
    the value today's code keeps, and a setting added since at its default, do not count)."""
    old, new = flatten(recorded), flatten(current)
    defaults = schema_defaults()
    keys = sorted(k for k in old.keys() | new.keys()
                  if k not in IGNORED and not k.endswith(IGNORED_SUFFIXES) and not k.startswith(IGNORED_PREFIXES)
                  and old.get(k) != new.get(k)
                  and not _tolerated(k, old.get(k, _ABSENT), new.get(k, _ABSENT), defaults))
    return {k: [old.get(k), new.get(k)] for k in keys}


def read_record(path: Path) -> dict:
    """A run.json: its ``config`` (the first start's settings) and ``resumes``; ConfigError if it is not one."""
    try:
        info = json.loads(path.read_text())
        if not isinstance(info["config"], dict):
            raise TypeError
    except (ValueError, KeyError, TypeError):
        raise ConfigError(f"{path} is not a run record of snakerl; allowed a run_dir whose run.json holds the "
                          "settings it was started with (or a new run_dir)") from None
    return info


def recorded_settings(run_dir: Path, record: str = RUN_INFO) -> dict | None:
    """The flat settings ``run_dir`` was last trained with: its record's (run.json's) first start with every forced
    resume's changes applied in order; None where there is no such record."""
    path = Path(run_dir) / record
    if not path.exists():
        return None
    info = read_record(path)
    flat = flatten(info["config"])
    for resume in info.get("resumes", []):
        flat |= {key: new for key, (_, new) in resume["changed"].items()}
    return flat


@contextlib.contextmanager
def lock(run_dir: Path) -> Iterator[None]:
    """Exclusive use of ``run_dir`` for this process; ConfigError naming the holder's pid if another has it."""
    path = Path(run_dir) / LOCK
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
    except OSError as err:  # ELOOP: a planted link, which would make the pid overwrite whatever it points to
        raise ConfigError(f"run_dir={str(run_dir)!r} is invalid: {path} cannot be opened as the run's lock file "
                          f"({err.strerror}); allowed a run directory whose run.lock is a plain file or absent") \
            from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            raise ConfigError(f"run_dir={str(run_dir)!r} is in use by another run (pid {holder}); allowed a run "
                              "directory no running process holds: wait for it to end or choose another run_dir") \
                from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)  # closing the descriptor releases the lock


def check_settings(run_dir: Path, current: dict, force: bool, own: tuple[str, ...] = (),
                   record: str = RUN_INFO) -> None:
    """Record ``current`` in a new run directory's ``record``; in a used one, refuse (or, forced, note) differing
    settings. The top-level keys ``own`` are a stage's own (recorded beside it) and not compared here."""
    path = Path(run_dir) / record
    if not path.exists():
        write_text_atomic(json.dumps({"config": current, "resumes": []}, indent=2) + "\n", path)
        return
    info = read_record(path)
    diff = differences({k: v for k, v in info["config"].items() if k not in own}, current)
    if not diff:
        return
    if not force:
        shown = ", ".join(f"{k} ({old!r} -> {new!r})" for k, (old, new) in list(diff.items())[:6])
        more = f" and {len(diff) - 6} more" if len(diff) > 6 else ""
        raise ConfigError(f"run_dir={str(run_dir)!r} was started with other settings: {shown}{more}; allowed the "
                          f"recorded settings (see its {path.name}), a new run_dir, or resume=force to go on anyway")
    info.setdefault("resumes", []).append({"time": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "forced": True,
                                           "command": " ".join(["python", *sys.argv]), "changed": diff})
    write_text_atomic(json.dumps(info, indent=2) + "\n", path)


@contextlib.contextmanager
def claim(run_dir: Path, current: dict, force: bool = False, own_stage: str | None = None) -> Iterator[None]:
    """Lock ``run_dir``, clear the temporary files of killed writes and check the settings, before any work.

    With ``own_stage`` (stage=train's ``train_<name>``), the controller's settings are that stage's: checked
    against its own record, so a controller can be trained alone into a run whose other stages used another."""
    with lock(run_dir):
        remove_stale_temps(run_dir)
        if own_stage is None:
            check_settings(run_dir, current, force)
        else:
            shared = {k: v for k, v in current.items() if k != "controller"}
            check_settings(run_dir, shared, force, own=("controller",))
            stage_dir = Path(run_dir) / own_stage
            stage_dir.mkdir(parents=True, exist_ok=True)
            check_settings(stage_dir, {"controller": current["controller"]}, force, record=OWN_SETTINGS)
        yield
