"""The Python API a notebook uses: the README's example runs as it is written, and each call refuses bad input
with one line naming the field."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def readme_example() -> str:
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## From Python"):]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_readme_notebook_example_runs(monkeypatch, capsys):
    monkeypatch.chdir(ROOT)
    code = readme_example()
    assert len(code.strip().splitlines()) <= 12
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    rollout = namespace["rollout"]
    assert rollout.batch_size[0] == 4 and rollout.batch_size[1] >= 1
    assert {"tonic_c1", "tonic_r2", "tonic_mixed"} <= set(rollout.keys())  # the contact-aware pair acted
    assert capsys.readouterr().out.strip()


def test_compose_checks_values_and_needs_no_registration():
    import snakerl
    from snakerl.config import ConfigError

    cfg = snakerl.compose(["env=test", "seed=3"])
    assert cfg.seed == 3 and cfg.env.obstacles.rows == 5 and cfg.controller.name == "contact_aware"
    with pytest.raises(ConfigError, match=r"algo.ppo.lr=inf is invalid"):
        snakerl.compose(["algo.ppo.lr=inf"])


def test_make_env_from_a_scenario_name_with_overrides():
    import snakerl
    from snakerl.config import ConfigError

    env = snakerl.make_env("test", num_envs=2, overrides=["env.obstacles.rows=2"])
    assert env.batch_size == (2,) and env.snake.n_obstacles == 12
    with pytest.raises(ConfigError, match="num_envs=0 is invalid"):
        snakerl.make_env("free", num_envs=0)


def test_load_controller_refuses_a_directory_that_is_no_stage(tmp_path):
    import snakerl
    from snakerl.config import ConfigError

    with pytest.raises(ConfigError, match="stage_dir=.* is invalid: allowed a trained stage directory"):
        snakerl.load_controller(tmp_path)
