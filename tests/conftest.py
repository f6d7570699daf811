"""Shared fixtures: one torch thread (the machine is shared), no telemetry, envs composed from configs/."""

from __future__ import annotations

import functools
import os
import subprocess
import sys
from pathlib import Path

os.environ["RERUN_ANALYTICS"] = "0"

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


@pytest.fixture(scope="session")
def smoke_pipeline(tmp_path_factory) -> Path:
    """One run of the whole pipeline through the CLI at budget=smoke, shared by the tests that read it."""
    run = tmp_path_factory.mktemp("smoke_pipeline")
    root = Path(CONFIG_DIR).parent
    env = {**os.environ, "RERUN_ANALYTICS": "0", "OMP_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, str(root / "experiments" / "train.py"), "stage=pipeline", f"run_dir={run}",
                           *SMOKE_PIPELINE, f"hydra.run.dir={run / 'hydra'}"], cwd=root, env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return run
