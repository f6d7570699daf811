"""Domain randomisation (env.randomize) and the robustness map (experiments/robustness.py).

Randomisation off is the nominal env bit for bit, whatever ranges the block holds; a draw pinned at a value is
the world whose config has that value, bit for bit (so every draw takes effect where the config's value would);
draws are seeded, recorded (observation keys, the collector's batches, Rerun) and leave the env's other random
streams alone. The map runs a 2 x 2 grid on the committed Table I networks, its nominal cell is
experiments/evaluate.py's evaluation on the same tasks, and its friction axis is the posts' coefficient.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from torchrl.envs.utils import ExplorationType, set_exploration_type

import snakerl
from snakerl.config import RANDOMIZED, ConfigError, to_object
from snakerl.env.randomize import WORLD_KEYS
from snakerl.evaluation.runner import controller_policy, evaluate_run

ROOT = Path(__file__).resolve().parent.parent
SEED0 = ROOT / "results" / "paper" / "seed0"
NOMINAL = {"lag": 0.08, "shell_friction": 0.3, "wheel_friction": 1.0, "link_mass": 1.0, "max_torque": 0.2,
           "noise_std": 0.03, "touch_noise": 0.0, "touch_threshold": 0.0, "push_speed": 0.0}
ON = ("env.randomize.enabled=true",)


def pinned(values: dict[str, float]) -> list[str]:
    """Overrides drawing exactly ``values`` (every other range null)."""
    return [*ON, *(f"env.randomize.{name}=" + (f"[{values[name]},{values[name]}]" if name in values else "null")
                   for name in RANDOMIZED)]


def roll(overrides, scenario: str = "train", snakes: int = 3, steps: int = 24, seed: int = 3):
    """Each step's outputs of a seeded env under random actions, with an episode end (a new draw) at step 10 and
    snake 0 held from step 16."""
    env = snakerl.make_env(scenario, num_envs=snakes, seed=seed,
                           overrides=["env.num_threads=1", "env.episode_steps=10", *overrides])
    g = torch.Generator().manual_seed(1)
    td, out = env.reset(), []
    out.append(td.clone())
    for i in range(steps):
        td["action"] = torch.rand(snakes, env.n + 1, generator=g) * 0.75 + 0.25
        if i == 16:
            env.hold(np.arange(snakes) == 0)
        td = env.step(td)
        out.append(td["next"].clone())
        td = env.maybe_reset(env.step_mdp(td))
    return env, out


def same(a: list, b: list, keys=None) -> bool:
    return all(torch.equal(x[k], y[k]) for x, y in zip(a, b) for k in (keys or x.keys()))


def test_randomisation_off_is_the_nominal_env_bit_for_bit():
    _, nominal = roll([])
    wide = ["env.randomize.lag=[0.01,1.0]", "env.randomize.touch_noise=[0.5,1.0]", "env.randomize.push_rate=5.0"]
    env, off = roll(wide)  # the block's ranges are inert while it is off
    assert same(nominal, off) and set(nominal[0].keys()) == set(off[0].keys())
    assert not env.world.models and env.pneumatics.noise_std == 0.03
    _, at_nominal = roll(pinned(NOMINAL) + ["env.randomize.push_rate=5.0"])  # every mechanism on, nominal draws
    assert same(nominal, at_nominal, nominal[0].keys())
    assert set(at_nominal[0].keys()) - set(nominal[0].keys()) == set(WORLD_KEYS.values())


@pytest.mark.parametrize("scenario, draw, config", [
    ("train", {"lag": 0.15, "shell_friction": 0.6, "wheel_friction": 0.8, "noise_std": 0.05},
     ["env.robot.pneumatics.lag=0.15", "env.robot.shell_friction=0.6", "env.robot.wheel_friction=0.8",
      "env.robot.pneumatics.noise_std=0.05"]),
    ("free", {"link_mass": 1.2, "max_torque": 0.22},
     ["env.robot.link_mass=0.048", "env.robot.pneumatics.max_torque=0.22"]),
])
def test_a_pinned_draw_is_the_world_of_that_config_value(scenario, draw, config):
    _, drawn = roll(pinned(draw), scenario)
    _, configured = roll(config, scenario)
    _, nominal = roll([], scenario)
    assert same(configured, drawn, configured[0].keys()) and not same(nominal, drawn, nominal[0].keys())


def test_draws_are_seeded_recorded_and_leave_the_other_streams_alone():
    env, first = roll(ON)
    _, again = roll(ON)
    _, other_seed = roll(ON, seed=4)
    _, nominal = roll([])
    assert same(first, again) and not torch.equal(first[0]["world_lag"], other_seed[0]["world_lag"])
    assert torch.equal(first[0]["goal_position"], nominal[0]["goal_position"])  # the task stream did not move
    cfg = env.cfg.randomize
    for name, key in WORLD_KEYS.items():
        low, high = getattr(cfg, name)
        values = first[1][key]
        assert key in env.observation_spec.keys() and values.shape == (3, env.n if name == "link_mass" else 1)
        assert ((values >= low * (1 - 1e-6)) & (values <= high * (1 + 1e-6))).all()
    episode = [td["world_lag"] for td in first]
    assert all(torch.equal(episode[1], e) for e in episode[1:11])  # held for the episode, drawn anew after it
    assert not torch.equal(episode[10], episode[11])

    from snakerl.training.collectors import make_collector
    collector = make_collector(None, env, None, 9, 9, 0)  # random actions: the batch keeps the draws per frame
    batch = next(iter(collector))
    collector.shutdown()
    assert all(batch[key].shape[:2] == (3, 3) and ("next", key) in batch.keys(True) for key in WORLD_KEYS.values())


def test_touch_noise_dead_band_and_pushes():
    env = snakerl.make_env("train", num_envs=2, seed=0, overrides=pinned({"touch_threshold": 0.5, "push_speed": 0.1})
                           + ["env.randomize.push_rate=10.0", "env.num_threads=1"])
    env.reset()
    touch = np.array([[0.0, 0.4, 0.5, 0.6] * (env.n + 1)] * 2)
    assert np.array_equal(env.world.sense(touch), np.where(touch > 0.5, touch, 0.0))
    start = env.physics.qvel_slice.start
    before = env.physics.state[:, start:start + 2].copy()
    env.world.push(np.array([0.0, np.pi / 2]), np.array([True, False]))  # rate x control_dt = 1: a push each step
    kick = env.physics.state[:, start:start + 2] - before
    assert np.isclose(abs(kick[0, 1]), 0.1) and kick[0, 0] == 0.0 and not kick[1].any()  # sideways, active only


def test_rerun_shows_each_draw(tmp_path, monkeypatch):
    from snakerl.viz import TrajectoryRecorder

    env = snakerl.make_env("train", num_envs=2, seed=0, overrides=[*ON, "env.num_threads=1"])
    data = env.reset()
    logged = {}
    with TrajectoryRecorder(tmp_path / "w.rrd", env, index=1) as recorder:
        log = recorder.rec.log
        monkeypatch.setattr(recorder.rec, "log", lambda path, entity, *a, **k: (logged.setdefault(path, entity),
                                                                               log(path, entity, *a, **k)))
        recorder.log_step(data, 0.0)
    assert {"world/lag", "world/shell_friction", "world/link_mass/link_1", "world/push_speed"} <= set(logged)


@pytest.mark.parametrize("override, field", [
    ("env.randomize.lag=[0.3,0.1]", "env.randomize.lag"),
    ("env.randomize.max_torque=[0.1,2.0]", "env.randomize.max_torque"),
    ("env.randomize.touch_noise=[-1,0]", "env.randomize.touch_noise"),
    ("env.randomize.log_uniform=[noise_std]", "env.randomize.noise_std"),
    ("env.randomize.log_uniform=[mass]", "env.randomize.log_uniform"),
    ("env.randomize.push_rate=-1", "env.randomize.push_rate"),
    ("grid.lag=[0.1,0.1]", "grid.lag"),
    ("grid.friction=[]", "grid.friction"),
])
def test_bad_settings_name_their_field(override, field):
    with pytest.raises(ConfigError, match=rf"^{field}=.* is invalid: allowed [^\n]*$"):
        snakerl.compose([override])


@pytest.mark.skipif(not (SEED0 / "fictitious_play" / "r2.pt").exists(), reason="needs the committed paper run")
def test_robustness_map_runs_a_2x2_grid_and_its_nominal_cell_is_evaluate(tmp_path):
    run = tmp_path / "run"  # the stages of the rows the three heatmapped differences pair: 5 of the 7 rows
    run.mkdir()
    for name in ("fictitious_play", "pretrain", "single_player", "run.json"):
        (run / name).symlink_to(SEED0 / name)
    out = tmp_path / "map"
    size = ["tests=2", "budget.eval_max_steps=20", "env.num_threads=1"]
    done = subprocess.run([sys.executable, "experiments/robustness.py", f"run_dir={run}", "grid=smoke", *size,
                           f"out={out}", f"hydra.run.dir={tmp_path / 'hydra'}"], cwd=ROOT, capture_output=True,
                          text=True, timeout=300, env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert done.returncode == 0, done.stderr[-2000:]
    folded = json.loads((out / "metrics.json").read_text())
    assert [(c["lag"], c["friction"]) for c in folded["cells"]] == [(0.08, 0.3), (0.08, 1.0), (0.15, 0.3), (0.15, 1.0)]
    paired = set(folded["cells"][0]["paired"])
    assert {"aware_minus_free", "aware_minus_single_player", "aware_minus_r2_neutral"} <= paired
    assert all((out / name).stat().st_size > 0 for name in ("table.md", "success.png", "paired.png"))
    with initialize_config_dir(version_base="1.3", config_dir=str(ROOT / "configs")):
        cfg = to_object(compose(config_name="config", overrides=["env=test", *size, f"out={tmp_path / 'eval'}"]))
    from experiments.robustness import cell_env
    from snakerl.training.rundir import flatten

    changed = {k for k, v in flatten(asdict(cell_env(cfg.env, 0.15, 1.0))).items() if flatten(asdict(cfg.env))[k] != v}
    assert changed == {"robot.pneumatics.lag", "robot.shell_friction"} and cell_env(cfg.env, 0.08, 0.3) == cfg.env
    evaluated = evaluate_run(cfg, cfg.env, run)
    cell = json.loads((out / "lag0.08_mu0.3" / "metrics.json").read_text())
    assert json.dumps(cell["controllers"]) == json.dumps(evaluated["controllers"])
    assert json.dumps(cell["paired"]) == json.dumps(evaluated["paired"])

    # a map killed in its last cell: the same command keeps the three cells done and evaluates the last again
    (out / "lag0.15_mu1" / "cell.json").unlink()
    (out / "metrics.json").unlink()
    again = subprocess.run(done.args, cwd=ROOT, capture_output=True, text=True, timeout=300,
                           env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert again.returncode == 0, again.stderr[-2000:]
    said = again.stdout + again.stderr
    assert said.count("kept from the map") == 3 and "cell lag0.15_mu1 took" in said, said[-2000:]
    resumed = json.loads((out / "metrics.json").read_text())
    for before, after in zip(folded["cells"], resumed["cells"]):
        assert json.dumps([before["controllers"], before["paired"]]) == json.dumps([after["controllers"],
                                                                                   after["paired"]])
    assert [c["wall_s"] for c in resumed["cells"][:3]] == [c["wall_s"] for c in folded["cells"][:3]]


def test_a_map_cell_s_key_is_what_its_numbers_depend_on(tmp_path):
    """A kept cell needs the same settings, world and network bytes; where results go, the threads and the grid
    do not count."""
    from experiments.robustness import cell_env, cell_key

    run = tmp_path / "run"
    (run / "pretrain").mkdir(parents=True)
    (run / "pretrain" / "c1.pt").write_bytes(b"weights")
    (run / "pretrain" / "checkpoint.pt").write_bytes(b"optimiser state")
    cfg = snakerl.compose(["env=test"])
    key = cell_key(cfg, cfg.env, run)
    same = snakerl.compose(["env=test", "out=elsewhere", "env.num_threads=2", "grid.lag=[0.3]"])
    assert cell_key(same, cfg.env, run) == key
    (run / "pretrain" / "checkpoint.pt").write_bytes(b"a later checkpoint")
    assert cell_key(cfg, cfg.env, run) == key
    assert cell_key(cfg, cell_env(cfg.env, 0.25, 0.3), run) != key
    assert cell_key(snakerl.compose(["env=test", "tests=7"]), cfg.env, run) != key
    (run / "pretrain" / "c1.pt").write_bytes(b"retrained")
    assert cell_key(cfg, cfg.env, run) != key


@pytest.mark.skipif(not (SEED0 / "fictitious_play" / "r2.pt").exists(), reason="needs the committed paper run")
def test_the_friction_axis_is_the_posts_coefficient():
    """The map's friction axis sets the shell's coefficient; giving the posts that coefficient instead (the
    snake's materials kept) is the same world bit for bit, since a contact takes the larger of its geoms' values
    and the silicone links' 1.0 is at least every value of the axis."""
    cfg = snakerl.compose(["env=test", "env.num_threads=1"])
    policy = controller_policy("obstacle_aware_ppoc_cpg", cfg, cfg.env, SEED0)

    def heads(overrides, posts=None):
        env = snakerl.make_env("test", num_envs=4, seed=0, overrides=["env.num_threads=1", *overrides], policy=policy)
        if posts is not None:
            model = env.base_env.snake.model  # the one model every snake steps with
            model.geom_friction[[model.body_geomadr[model.body(f"obstacle{j}").id]
                                 for j in range(env.base_env.snake.n_obstacles)], 0] = posts
        td, out = env.reset(), []
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            for _ in range(120):
                td = env.step(policy(td))
                out.append(td["next", "head_position"])
                td = env.step_mdp(td)
        return torch.stack(out)

    shell = heads(["env.robot.shell_friction=0.6"])
    assert torch.equal(shell, heads([], posts=0.6)) and not torch.equal(shell, heads([]))
