"""The README's "Extending snakerl" examples, each run as a user would: (a) a controller defined outside the package
and named only in a YAML trains and gets a row of evaluate's table; (b) a new scenario YAML reaches fictitious play
and evaluation; the layouts a scenario can name."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
PLUGINS = ROOT / "tests" / "plugins"
SMOKE = ["budget=smoke", "env.num_threads=1"]


def run(script: str, *args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    done = subprocess.run([sys.executable, f"experiments/{script}", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=600, env=os.environ | (env or {}))
    assert done.returncode == 0, done.stderr[-3000:]
    return done


def test_a_controller_outside_the_package_trains_and_gets_a_row(tmp_path, smoke_pipeline):
    """Trained alone into a copy of the smoke pipeline's run (its own settings beside the stage), it is evaluated
    beside the paper's rows and loads as a notebook would load it."""
    import snakerl
    from conftest import SMOKE_PIPELINE
    from snakerl.controllers import CONTROLLERS

    plugin = [f"hydra.searchpath=[file://{PLUGINS / 'conf'}]", "controller=mlp_gaussian"]
    env = {"PYTHONPATH": os.pathsep.join([str(PLUGINS), str(ROOT)])}  # this checkout's snakerl, not an install's
    shutil.copytree(smoke_pipeline, tmp_path / "run", ignore=shutil.ignore_patterns("run.lock", "*.rrd"))
    run("train.py", "stage=train", f"run_dir={tmp_path / 'run'}", f"hydra.run.dir={tmp_path / 'h1'}", *SMOKE,
        *SMOKE_PIPELINE[1:], *plugin, "controller.params.hidden=24", env=env)
    stage = tmp_path / "run" / "train_mlp_gaussian"
    assert (stage / "mlp_gaussian.pt").is_file() and (stage / "curves.csv").is_file()
    assert json.loads((stage / "controller.json").read_text())["config"]["controller"]["params"]["hidden"] == 24
    run("evaluate.py", f"run_dir={tmp_path / 'run'}", "tests=2", f"out={tmp_path / 'eval'}",
        f"hydra.run.dir={tmp_path / 'h2'}", *SMOKE, *plugin, "controller.params.hidden=24", env=env)
    metrics = json.loads((tmp_path / "eval" / "metrics.json").read_text())
    assert {"obstacle_aware_ppoc_cpg", "mlp_gaussian"} <= set(metrics["controllers"])
    assert metrics["controllers"]["mlp_gaussian"]["tests"] == 2
    assert "| mlp_gaussian (ours) |" in (tmp_path / "eval" / "table.md").read_text()
    sys.path.insert(0, str(PLUGINS))
    try:  # registered first, as a notebook would; built with its own hidden=24, not the run's paper controller's
        CONTROLLERS.lookup("mlp_gaussian", "mlp_gaussian.spec", "controller._target_")
        policy = snakerl.load_controller(stage)
    finally:
        sys.path.remove(str(PLUGINS))
    assert "action" in policy(snakerl.make_env("train", num_envs=1, seed=0).reset()).keys()


def test_an_unknown_controller_is_refused_naming_the_registered_ones(tmp_path):
    done = subprocess.run([sys.executable, "experiments/train.py", "stage=train", "controller.name=nowhere",
                           f"run_dir={tmp_path / 'run'}", f"hydra.run.dir={tmp_path / 'h'}", *SMOKE], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "error: controller='nowhere' is invalid: allowed contact_aware|ppoc_cpg|vanilla_ppo"]
    assert not (tmp_path / "run").exists()


def test_a_new_scenario_reaches_fictitious_play_and_evaluation(tmp_path):
    """configs/env/random_posts.yaml plays the training and the test role: run.json records it for both, and the
    evaluation's table names its field."""
    roles = ["scenarios.train=random_posts", "scenarios.test=random_posts"]
    for stage in ("pretrain", "fictitious_play"):
        run("train.py", f"stage={stage}", f"run_dir={tmp_path / 'run'}", f"hydra.run.dir={tmp_path / stage}",
            *SMOKE, *roles)
    recorded = json.loads((tmp_path / "run" / "run.json").read_text())["config"]
    assert recorded["scenarios"]["train"] == "random_posts"
    assert recorded["env"]["train"]["obstacles"]["layout"] == "random_posts"
    assert recorded["env"]["test"]["scenario"] == "random_posts"
    run("evaluate.py", f"run_dir={tmp_path / 'run'}", "tests=2", f"out={tmp_path / 'eval'}",
        f"hydra.run.dir={tmp_path / 'h'}", *SMOKE, *roles)
    metrics = json.loads((tmp_path / "eval" / "metrics.json").read_text())
    assert metrics["scenario"].startswith("random_posts scenario: random_posts12 field")
    assert "obstacle_aware_ppoc_cpg" in metrics["controllers"]


def test_train_py_refuses_env_for_a_role(tmp_path):
    done = subprocess.run([sys.executable, "experiments/train.py", "env=random_posts", f"run_dir={tmp_path / 'run'}",
                           f"hydra.run.dir={tmp_path / 'h'}", *SMOKE], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 2 and "scenarios.train=NAME" in done.stderr
    assert not (tmp_path / "run").exists()


# ------------------------------------------------------------------------------------------------- layouts
def layout_field(env_config, *overrides: str, tasks: int = 64) -> np.ndarray:
    from snakerl.env.task import obstacle_field

    cfg = env_config("train", *overrides, "env.obstacles.noise_std=0")
    start = np.zeros((tasks, 2))
    goal = np.tile([1.5, 0.0], (tasks, 1))  # along +x: the task frame is the world frame
    return obstacle_field(cfg, start, goal, np.random.default_rng(0)) - [0.75, 0.0]


def surface_gaps(points: np.ndarray, radius: float) -> np.ndarray:
    d = np.linalg.norm(points[:, :, None] - points[:, None], axis=-1) - 2 * radius
    return d[:, ~np.eye(points.shape[1], dtype=bool)]


def test_grid_has_its_own_row_and_column_spacing(env_config):
    field = layout_field(env_config, "env.obstacles.rows=2", "env.obstacles.cols=3", "env.obstacles.spacing=0.1",
                         "env.obstacles.row_spacing=0.3")
    along, across = np.unique(field[0, :, 0].round(9)), np.unique(field[0, :, 1].round(9))
    np.testing.assert_allclose(np.diff(along), [0.3 + 0.04])
    np.testing.assert_allclose(np.diff(across), [0.1 + 0.04] * 2)


def test_random_posts_keep_their_minimum_gap_inside_the_extent(env_config):
    field = layout_field(env_config, "env.obstacles.layout=random_posts", "env.obstacles.count=10",
                         "env.obstacles.min_gap=0.1", "env.obstacles.extent=[0.8,0.6]")
    assert field.shape == (64, 10, 2)
    assert surface_gaps(field, 0.02).min() >= 0.1 - 1e-9
    assert np.abs(field[..., 0]).max() <= 0.4 and np.abs(field[..., 1]).max() <= 0.3
    assert len({tuple(f.round(6).ravel()) for f in field}) == 64  # every task draws its own field


def test_random_posts_that_cannot_fit_are_refused(env_config):
    from snakerl.config import ConfigError

    with pytest.raises(ConfigError, match="env.obstacles.count=50 is invalid"):
        layout_field(env_config, "env.obstacles.layout=random_posts", "env.obstacles.count=50",
                     "env.obstacles.extent=[0.2,0.2]", tasks=1)


def test_corridor_is_two_walls_around_a_free_width(env_config):
    field = layout_field(env_config, "env.obstacles.layout=corridor", "env.obstacles.rows=5",
                         "env.obstacles.width=0.3", tasks=1)[0]
    assert field.shape == (10, 2)
    np.testing.assert_allclose(np.sort(np.unique(field[:, 1].round(9))), [-0.17, 0.17])  # width / 2 + radius
    assert np.allclose(np.diff(np.sort(field[:5, 0])), 0.08 + 0.04)


def test_an_unknown_layout_names_the_registered_ones(env_config):
    from snakerl import make_env
    from snakerl.config import ConfigError

    with pytest.raises(ConfigError, match=r"env.obstacles.layout='maze' is invalid: allowed grid\|random_posts\|corridor"):
        make_env(env_config("train", "env.obstacles.layout=maze"))


def test_a_controller_named_as_a_paper_row_gets_its_own_train_row():
    import snakerl
    from snakerl.evaluation.runner import ROWS, cases, row

    assert ROWS["vanilla_ppo"].stage == "vanilla"
    assert row("train_vanilla_ppo").stage == "train_vanilla_ppo"
    assert cases(snakerl.compose([]))["train_vanilla_ppo"].kind == "vanilla_ppo"


def test_a_plugin_run_builds_the_papers_controllers_from_their_own_yaml():
    """With controller=<plugin>, the paper's rows of the same run dir are built from contact_aware.yaml, not from
    the plugin's config (whose R2 settings are the schema's defaults)."""
    import snakerl
    from snakerl.config import ControllerConfig
    from snakerl.controllers import as_controller

    plugin = ControllerConfig(name="mlp_gaussian", _target_="mlp_gaussian.spec")
    paper = as_controller(plugin, "contact_aware")
    assert paper == snakerl.compose(["controller=contact_aware"]).controller and paper.r2_reflex_gain == -1.5
    assert as_controller(paper, "ppoc_cpg").r2_reflex_gain == -1.5  # the paper's three share one config


def test_evaluation_refuses_a_run_trained_with_a_retired_setting(tmp_path):
    import json

    import snakerl
    from snakerl.config import ConfigError
    from snakerl.evaluation.runner import check_trained_settings

    cfg = snakerl.compose(["env=test"])
    record = {"config": {"controller": {"mixing": {"w1": 0.5, "w2": 0.5, "mode": "linear"}}},
              "resumes": [{"changed": {"controller.mixing.mode": ["linear", "residual"]}}]}
    (tmp_path / "run.json").write_text(json.dumps(record))
    with pytest.raises(ConfigError, match=r"controller\.mixing\.mode='residual', a setting retired from the core"):
        check_trained_settings(cfg, cfg.env, tmp_path)
    record["resumes"] = []
    (tmp_path / "run.json").write_text(json.dumps(record))
    check_trained_settings(cfg, cfg.env, tmp_path)  # linear: what today's code keeps


# ------------------------------------------------------------------------------------------------- reward terms
def tonic_effort(inputs) -> np.ndarray:
    """A reward term a user might register: minus the squared distance of the tonic inputs from the balanced gait."""
    return -((inputs.tonic_input - 0.5) ** 2).sum(axis=1)


def test_a_registered_reward_term_joins_the_reward_and_leaves_table_i_s_networks_acting_as_before(env_config):
    """A term registered by name and weighted in the config: the env reports it as r_<name> and adds weight x term
    to the reward; the committed obstacle-aware pair loads and moves exactly as without it."""
    from torchrl.envs.utils import check_env_specs

    import snakerl
    from snakerl.env.reward import REWARD_TERMS
    from snakerl.evaluation.runner import run_tests

    if "tonic_effort" not in REWARD_TERMS:
        REWARD_TERMS.register("tonic_effort", tonic_effort)
    plain = env_config("test", "env.num_threads=1")
    weighted = env_config("test", "env.num_threads=1", "++env.reward.terms.tonic_effort=0.5")
    assert weighted.reward.terms == {"tonic_effort": 0.5}
    policy = snakerl.load_controller(ROOT / "results" / "paper" / "seed0" / "fictitious_play")
    check_env_specs(snakerl.make_env(weighted, num_envs=2, policy=policy), seed=0)
    a, b = (run_tests(cfg, policy, 4, 60, seed=0) for cfg in (plain, weighted))
    for key in ("success", "failure", "duration_s", "head_path_m", "com_path_m", "jam_time_s"):
        np.testing.assert_array_equal(a[key], b[key])
    assert (b["reward"] < a["reward"]).all()  # the term is <= 0 and was paid on every running step

    env = snakerl.make_env(weighted, num_envs=2, seed=0, policy=policy)
    td = env.step(policy(env.reset()))["next"]
    expected = -((td["tonic_input"].double() - 0.5) ** 2).sum(-1, keepdim=True)
    np.testing.assert_allclose(td["r_tonic_effort"].numpy(), expected.numpy(), rtol=1e-6)
    np.testing.assert_allclose(td["reward"].numpy(), (td["r_goal"] + td["r_att"] + td["r_rep"]
                                                       + 0.5 * td["r_tonic_effort"]).numpy(), rtol=1e-5, atol=1e-7)


def test_an_unregistered_reward_term_is_refused_naming_the_field(env_config):
    from snakerl import make_env
    from snakerl.config import ConfigError

    with pytest.raises(ConfigError, match=r"env.reward.terms='nowhere' is invalid"):
        make_env(env_config("train", "++env.reward.terms.nowhere=1.0"))



# ------------------------------------------------------------------------------------------------------ sensors
def test_a_sensor_outside_the_package_is_observed_and_leaves_table_i_s_networks_acting_as_before(monkeypatch):
    """tests/plugins/tail_velocity.py, named only by its path in a scenario YAML: the env emits it (with the built-in
    head IMU beside it) under its name and spec; the committed obstacle-aware pair loads and moves exactly as
    without them, and the sensors read what they measure."""
    from torchrl.envs.utils import check_env_specs

    import snakerl
    from snakerl.evaluation.runner import run_tests

    monkeypatch.syspath_prepend(str(PLUGINS))
    plain = snakerl.compose(["env=test", "env.num_threads=1"]).env
    sensed = snakerl.compose([f"hydra.searchpath=[file://{PLUGINS / 'conf'}]", "env=test_tail_velocity",
                              "env.num_threads=1", "++env.sensors.imu=null"]).env
    assert sensed.sensors == {"tail_velocity": "tail_velocity.sensor", "imu": None}
    policy = snakerl.load_controller(ROOT / "results" / "paper" / "seed0" / "fictitious_play")
    env = snakerl.make_env(sensed, num_envs=2, seed=0, policy=policy)
    check_env_specs(env, seed=0)
    assert env.observation_spec["tail_velocity"].shape[-1] == 3 and env.observation_spec["imu"].shape[-1] == 6
    a, b = (run_tests(cfg, policy, 4, 60, seed=0) for cfg in (plain, sensed))
    for key in ("success", "failure", "duration_s", "head_path_m", "com_path_m", "jam_time_s", "reward"):
        np.testing.assert_array_equal(a[key], b[key])

    rollout = env.rollout(20, policy)
    gravity = rollout["next", "imu"][..., 5]  # the accelerometer's z in the head frame: the ground holds the head up
    assert ((gravity > 8.0) & (gravity < 11.6)).float().mean() > 0.9
    np.testing.assert_array_equal(rollout["tail_velocity"][:, 0].numpy(), 0.0)  # zeros at the reset, then motion
    assert rollout["next", "tail_velocity"].abs().max() > 1e-3


def test_a_sensor_whose_scale_does_not_match_its_values_is_refused(env_config):
    from snakerl import make_env
    from snakerl.config import ConfigError
    from snakerl.robot.sensors import SENSORS, Sensor

    if "short_scale" not in SENSORS:
        SENSORS.register("short_scale", Sensor(add=SENSORS["imu"].add, scale=lambda cfg: [1.0]))
    with pytest.raises(ConfigError, match=r"env.sensors.short_scale is invalid: its MuJoCo sensors give 6 values"):
        make_env(env_config("train", "++env.sensors.short_scale=null"))
    with pytest.raises(ConfigError, match=r"env.sensors='nowhere' is invalid: allowed imu"):
        make_env(env_config("train", "++env.sensors.nowhere=null"))


def test_c1_reads_a_sensor_it_is_given_and_starts_from_a_c1_that_read_none():
    """``controller.c1_extra_inputs``: C1 reads the named keys after its own (here the head IMU and the CPG's output);
    Table I's C1 loads into it with those inputs' weights at 0 and acts as before (to float32 rounding: the first
    layer's sums have more terms), and the new weights do act on what the keys hold. An unknown name is refused naming the readable ones."""
    from dataclasses import replace

    import torch
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    import snakerl
    from snakerl.config import ConfigError, to_object
    from snakerl.controllers import build_controller, load_networks

    cfg = to_object(snakerl.compose(["env=test", "env.num_threads=1", "++env.sensors.imu=null"]))
    stage = ROOT / "results" / "paper" / "seed0" / "fictitious_play"
    plain = build_controller(cfg.controller, cfg.env)
    wide = build_controller(replace(cfg.controller, c1_extra_inputs=["imu", "cpg_output"]), cfg.env)
    load_networks(plain, stage)
    load_networks(wide, stage)
    c1 = wide.networks["c1"]
    assert c1.in_keys[-3:] == ["imu", "cpg_output", "is_init"] and c1.extra_width == 6 + cfg.env.robot.n_links
    env = snakerl.make_env(cfg.env, num_envs=3, seed=0, policy=wide.policy)
    td = env.reset()
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(10):
            wide_td, plain_td = wide.policy(td.clone()), plain.policy(td.clone())
            torch.testing.assert_close(wide_td["c1_action"], plain_td["c1_action"], rtol=0, atol=1e-6)
            assert torch.equal(wide_td["option"], plain_td["option"])
            td = env.step_mdp(env.step(wide.policy(td)))
        assert td["cpg_output"].abs().max() > 0.01 and td["imu"].abs().max() > 0.1
        c1.actor.net[0].weight[:, -c1.extra_width:].normal_()
        assert not torch.equal(wide.policy(td.clone())["c1_action"], plain.policy(td.clone())["c1_action"])
    with pytest.raises(ConfigError, match=r"controller.c1_extra_inputs=\['speed'\] is invalid \(speed\): allowed "
                                          r"names from contact\|nearest_obstacle\|cpg_output\|imu"):
        build_controller(replace(cfg.controller, c1_extra_inputs=["speed"]), cfg.env)
