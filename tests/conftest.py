"""Shared fixtures: one torch thread (the machine is shared), no telemetry, nothing written under the user's
home but Warp's kernel cache, envs composed from configs/."""

from __future__ import annotations

import atexit
import functools
import json
import os
import pwd
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

# Rerun's CLI ignores RERUN_ANALYTICS: it reads its config file and turns analytics off (writing nothing) when
# CI is set. HOME and the XDG directories point into a temporary directory, for this process and every
# subprocess, so that no tool the suite runs (rerun, matplotlib, torch) writes under the user's home.
REAL_HOME = Path(pwd.getpwuid(os.getuid()).pw_dir)
TEST_HOME = Path(tempfile.mkdtemp(prefix="snakerl-test-home-"))
# Except Warp's kernel cache: compiled kernels (about a minute to build on 2 cores) stay where Warp keeps them
# for this user, so that the next run, and a fresh clone's (CI), load them instead of compiling again.
os.environ.setdefault("WARP_CACHE_PATH", os.path.join(os.environ.get("XDG_CACHE_HOME", REAL_HOME / ".cache"), "warp"))
atexit.register(shutil.rmtree, TEST_HOME, ignore_errors=True)
os.environ.update(CI="1", HOME=str(TEST_HOME), XDG_CONFIG_HOME=str(TEST_HOME / ".config"),
                  XDG_DATA_HOME=str(TEST_HOME / ".local" / "share"), XDG_CACHE_HOME=str(TEST_HOME / ".cache"),
                  MPLCONFIGDIR=str(TEST_HOME / ".config" / "matplotlib"))

import pytest
import torch
from hydra import compose, initialize_config_dir
from torchrl.envs.utils import step_mdp

import snakerl.config  # noqa: F401  registers the schemas the YAML files name
from snakerl.config import EnvConfig, to_object

torch.set_num_threads(1)
CONFIG_DIR = str(Path(__file__).resolve().parent.parent / "configs")


@functools.lru_cache(maxsize=None)
def _compose_env(scenario: str, overrides: tuple[str, ...]):
    with initialize_config_dir(version_base="1.3", config_dir=CONFIG_DIR):
        return compose(config_name="config", overrides=[f"env={scenario}", *overrides]).env


@pytest.fixture(scope="session")
def env_config():
    """``env_config("train", "env.episode_steps=5")`` -> a fresh EnvConfig read from configs/env/train.yaml."""

    def make(scenario: str, *overrides: str) -> EnvConfig:
        return to_object(_compose_env(scenario, overrides), EnvConfig)

    return make


def drive(env, action: torch.Tensor, steps: int, td=None):
    """Hold ``action`` for ``steps`` control steps from ``td`` (default: a reset); returns (last td, stacked outputs)."""
    td = env.reset() if td is None else td
    outputs = []
    for _ in range(steps):
        td["action"] = action
        td = env.step(td)
        outputs.append(td["next"].clone())
        td = step_mdp(td)
    return td, torch.stack(outputs, dim=1)


@pytest.fixture(name="drive", scope="session")
def drive_fixture():
    return drive


SMOKE_PIPELINE = ("budget=smoke", "algo.fp.epsilon=0")  # epsilon 0: fictitious play runs both rounds (R1, C2)


def pytest_collection_modifyitems(items):
    """Under pytest-xdist (``--dist loadgroup``) a file's tests run on one worker, so its module fixtures are
    built once, and every test that reads ``smoke_pipeline`` joins one group, so the session fixture is too."""
    for item in items:
        shared = "smoke_pipeline" in getattr(item, "fixturenames", ())
        item.add_marker(pytest.mark.xdist_group("smoke_pipeline" if shared else item.path.stem))


@pytest.fixture(scope="session")
def smoke_pipeline(tmp_path_factory) -> Path:
    """One run of the whole pipeline through the CLI at budget=smoke, shared by the tests that read it; what it
    printed is kept beside Hydra's log, in ``hydra/stdout.txt`` and ``hydra/stderr.txt``."""
    run = tmp_path_factory.mktemp("smoke_pipeline")
    root = Path(CONFIG_DIR).parent
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, str(root / "experiments" / "train.py"), "stage=pipeline", f"run_dir={run}",
                           *SMOKE_PIPELINE, f"hydra.run.dir={run / 'hydra'}"], cwd=root, env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    (run / "hydra" / "stdout.txt").write_text(done.stdout)
    (run / "hydra" / "stderr.txt").write_text(done.stderr)
    return run


ENTRY_HELPER = r"""
import contextlib, io, json, runpy, sys, traceback
from hydra.core.global_hydra import GlobalHydra
cases = json.loads(sys.argv[1])
mains = {}
results = []
for script, argv in cases:
    if script not in mains:
        mains[script] = runpy.run_path(script)  # the module's Hydra entry point, not run yet
    module = mains[script]
    GlobalHydra.instance().clear()
    err, code = io.StringIO(), 0
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            sys.argv = [script, *(module["rewrite_argv"](argv) if "rewrite_argv" in module else argv)]
            module["main"]()
        except SystemExit as exit_:
            code = exit_.code if isinstance(exit_.code, int) else (0 if exit_.code is None else 1)
        except BaseException:  # what would reach the interpreter and print a traceback
            traceback.print_exc()
            code = 1
    results.append([code, err.getvalue()])
print(json.dumps(results))
"""


def run_entry_points(cases: list[tuple[str, list[str]]], hydra_dir: Path, timeout: int = 240) -> list[tuple[int, str]]:
    """Run each (experiments/<script>.py, argv) through its real Hydra entry point, all in one helper process
    (one import of torch/torchrl instead of one per case), Hydra's output under ``hydra_dir/<case>``; returns
    (exit code, stderr) per case."""
    root = Path(CONFIG_DIR).parent
    cases = [(str(root / "experiments" / script), [*argv, f"hydra.run.dir={hydra_dir / str(i)}"])
             for i, (script, argv) in enumerate(cases)]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    env.pop("HYDRA_FULL_ERROR", None)
    proc = subprocess.run([sys.executable, "-c", ENTRY_HELPER, json.dumps(cases)], cwd=root, env=env,
                          capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return [tuple(r) for r in json.loads(proc.stdout.strip().splitlines()[-1])]
