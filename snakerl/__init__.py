"""snakerl: contact-aware CPG-based locomotion of a soft snake robot, on TorchRL and MuJoCo.

The Python API a notebook uses (the entry points in experiments/ are built on the same pieces):

- :func:`compose`: the validated config for a list of Hydra overrides, as ``experiments/train.py`` sees it;
- :func:`make_env`: a batched ``SnakeEnv`` from a scenario name (``"free"``, ``"train"``, ``"test"``) or a config,
  with the primers of the policy that will run in it (C1's option memory);
- :func:`load_controller`: a trained stage's deterministic policy, ready to act in that env.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

CONFIG_DIR = str(Path(__file__).resolve().parent.parent / "configs")


def compose(overrides: Sequence[str] = ()):
    """The checked :class:`snakerl.config.Config` for Hydra ``overrides`` (``["env=train", "seed=3"]``).

    Reads ``configs/`` through Hydra's compose API; inside a running Hydra app (an entry point) it composes
    there. A bad value raises ``snakerl.config.ConfigError`` naming the field."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from snakerl.config import to_object

    if GlobalHydra.instance().is_initialized():
        return to_object(hydra_compose(config_name="config", overrides=list(overrides)))
    with initialize_config_dir(version_base="1.3", config_dir=CONFIG_DIR):
        return to_object(hydra_compose(config_name="config", overrides=list(overrides)))


def make_env(env_cfg="train", num_envs: int = 1, seed: int = 0, overrides: Sequence[str] = (), policy=None):
    """A SnakeEnv (TorchRL EnvBase, batch_size [num_envs]) for a scenario name (with ``env.*`` ``overrides``),
    an env config node or an ``EnvConfig``. The config is checked first; a bad value raises ``ConfigError``.

    ``policy``: the module that will act in it. Where it keeps state between steps (C1's option memory, any
    module with ``make_tensordict_primer()``), the env is ``TransformedEnv(env, primer)`` with the primers
    ``torchrl.modules.utils.get_primers_from_module`` finds; the SnakeEnv itself is its ``base_env`` (attributes
    such as ``env.hold`` or ``env.task`` reach it through the wrapper)."""
    from snakerl import mujoco_log
    from snakerl.config import ConfigError, EnvConfig, to_object
    from snakerl.env.snake_env import SnakeEnv

    mujoco_log.install()
    if isinstance(env_cfg, str):
        env_cfg = compose([f"env={env_cfg}", *overrides]).env
    elif overrides:
        raise ConfigError("overrides=... is invalid with a config object: allowed only with a scenario name")
    cfg = to_object(env_cfg, EnvConfig)
    if not isinstance(cfg, EnvConfig):
        raise TypeError(f"env_cfg must be a scenario name, an EnvConfig or a config node, got {type(cfg).__name__}")
    if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
        raise ConfigError(f"num_envs={num_envs!r} is invalid: allowed an integer >= 1")
    env = SnakeEnv(cfg, num_envs=num_envs, seed=seed)
    if policy is None:
        return env
    from torchrl.envs import TransformedEnv
    from torchrl.modules.utils import get_primers_from_module

    primer = get_primers_from_module(policy, warn=False)
    return env if primer is None else TransformedEnv(env, primer)


def load_controller(stage_dir, env_cfg=None):
    """The deterministic policy of a trained stage directory (``runs/a/fictitious_play``), built with the
    settings its run recorded (run.json). ``env_cfg`` (default: the test scenario) sets the robot it drives."""
    from snakerl.evaluation.runner import stage_policy

    return stage_policy(Path(stage_dir), env_cfg)


__all__ = ["compose", "make_env", "load_controller"]
