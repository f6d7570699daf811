"""The mujoco_warp backend (env.physics.backend=warp) on Warp's CPU device, against MuJoCo's C engine: qpos and
touch signs (experiments/bench/warp_parity.py's scenario), divergences, the env's specs, per-snake model values
(domain randomisation), a smoke training through the CLI, and the one-line error of a bad backend.

One set of kernels serves the file (they depend on neither the number of snakes nor the posts); they compile once
into Warp's kernel cache, which tests/conftest.py keeps across runs."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from snakerl import make_env
from snakerl.config import ConfigError
from test_pipeline import train

needs_warp = pytest.mark.skipif(importlib.util.find_spec("mujoco_warp") is None,
                                reason="mujoco_warp is not installed (pip install -e '.[warp]')")
STEPS = 100  # control windows of 10 physics steps


@pytest.fixture(scope="module")
def parity(env_config):
    from experiments.bench.warp_parity import run_parity

    return run_parity(env_config("train"), num_envs=4, steps=STEPS)


@needs_warp
def test_free_snakes_keep_the_c_engine_s_qpos_for_100_control_steps(parity):
    assert parity["free_qpos_diff"].shape == (STEPS,)
    assert parity["free_qpos_diff"].max() < 1e-3, parity["free_qpos_diff"][-1]


@needs_warp
def test_touch_signs_agree_wherever_either_engine_reports_a_clear_contact(parity):
    from experiments.bench.warp_parity import sign_agreement

    signs = sign_agreement(parity["f_c"], parity["f_w"])
    assert signs["clear"] > 100  # the corridor's posts are touched
    assert signs["opposite"] == 0 and signs["same_sign"] > 0.85, signs  # measured: 0.93 (onsets, releases)


@needs_warp
def test_a_diverged_snake_is_flagged_and_restarts_alone(parity):
    from snakerl.robot.batch import QVEL_LIMIT

    physics = parity["physics"]
    state = physics.state
    state[1, physics.qvel_slice.start] = float("nan")
    state[2, physics.qvel_slice.start + 8] = 10 * QVEL_LIMIT
    physics.state = state
    touch, velocity, curvature = physics.step(np.zeros((4, 10, physics.snake.n_links)))
    assert physics.diverged.tolist() == [False, True, True, False]
    np.testing.assert_allclose(physics.state[1:3], np.tile(physics.initial_state, (2, 1)), atol=1e-6)
    assert np.isfinite(physics.state).all() and not touch[1:3].any() and not curvature[1:3].any()


@needs_warp
def test_the_warp_env_has_the_c_engine_env_s_keys_and_specs(env_config):
    from snakerl.robot.warp_batch import WarpBatchPhysics

    env = make_env(env_config("train", "env.physics.backend=warp"), num_envs=2, seed=0)
    assert isinstance(env.physics, WarpBatchPhysics)
    check_env_specs(env, seed=0)
    reference = make_env(env_config("train"), num_envs=2, seed=0)
    assert env.full_observation_spec == reference.full_observation_spec
    assert env.full_action_spec == reference.full_action_spec and env.full_done_spec == reference.full_done_spec
    td = env.rollout(3)
    assert td["next", "contact"].dtype == torch.float32 and not td["next", "diverged"].any()


@needs_warp
def test_smoke_training_runs_on_warp_through_the_cli(tmp_path):
    tiny = ["budget.num_envs=2", "budget.frames_per_batch=16", "budget.pretrain_frames=16", "algo.ppo.minibatch_size=16"]
    result = train("stage=pretrain", "budget=smoke", *tiny, "env.physics.backend=warp", f"run_dir={tmp_path}",
                   f"hydra.run.dir={tmp_path}/hydra")
    assert result.returncode == 0, result.stderr[-3000:]
    info = json.loads((tmp_path / "pretrain" / "run.json").read_text())
    assert info["env_steps"] == 16 and (tmp_path / "pretrain" / "c1.pt").exists()
    assert "mujoco_warp on cpu: 2 snakes" in result.stdout + result.stderr


def test_a_bad_backend_is_one_line_naming_the_field_and_the_choices(env_config):
    with pytest.raises(ConfigError, match=r"^env\.physics\.backend='bullet' is invalid: allowed mujoco\|warp$"):
        env_config("train", "env.physics.backend=bullet")
    with pytest.raises(ConfigError, match=r"^env\.physics\.device='gpu' is invalid: allowed cpu\|cuda\|cuda:N$"):
        env_config("train", "env.physics.device=gpu")



@needs_warp
def test_each_warp_world_steps_with_its_snake_s_drawn_model_values(env_config):
    """Randomised frictions, link masses and torques on free snakes: each warp world keeps the C engine's snake
    with the same draw (qpos within 1e-3 for 30 control steps), while the draws themselves move the snakes apart
    by far more; a push reaches the warp state."""
    from experiments.bench.warp_parity import wave

    ranges = ["env.randomize.enabled=true", "env.randomize.shell_friction=[0.2,1.0]", "env.num_threads=1",
              "env.randomize.wheel_friction=[0.5,1.5]", "env.randomize.link_mass=[0.5,1.5]",
              "env.randomize.max_torque=[0.1,0.3]", "env.randomize.push_rate=10.0", "env.randomize.push_speed=[0.1,0.1]"]
    engines = [make_env(env_config("free", *ranges, *backend), num_envs=4, seed=5)
               for backend in ([], ["env.physics.backend=warp"])]
    nominal = make_env(env_config("free"), num_envs=4, seed=5)
    for env in (*engines, nominal):
        env.reset()
    c, w = (env.physics for env in engines)
    assert np.ptp(engines[1].world.values["link_mass"], axis=0).min() > 0.1  # four different worlds
    cfg = engines[0].cfg
    for step in range(30):
        torque = wave(step, 4, cfg.substeps, 4, cfg.physics_dt, cfg.robot.pneumatics.max_torque)
        for physics in (c, w, nominal.physics):
            physics.step(torque)
        assert np.abs(c.qpos - w.qpos).max() < 1e-3, step
    assert np.abs(nominal.physics.qpos - c.qpos).max() > 1e-2
    start = w.qvel_slice.start
    before = w.state[:, start:start + 2]
    engines[1].world.push(np.zeros(4), np.array([True, True, False, False]))
    kick = w.state[:, start:start + 2] - before
    np.testing.assert_allclose(np.abs(kick[:2, 1]), 0.1, rtol=1e-5)
    assert not kick[2:].any()


@needs_warp
def test_the_cpg_and_pneumatics_on_the_device_follow_the_host_s(env_config, drive):
    """The warp env makes each window's torques on the device: without pressure noise, and with a drawn lag per
    snake, its snakes follow the C engine env's (host CPG and pneumatics, float64) for 30 control steps; with
    noise, the same seed gives the same run and another seed another."""
    quiet = ["env.robot.pneumatics.noise_std=0", "env.randomize.enabled=true", "env.randomize.lag=[0.04,0.25]",
             "env.randomize.shell_friction=null", "env.randomize.wheel_friction=null",
             "env.randomize.link_mass=null", "env.randomize.max_torque=null", "env.randomize.noise_std=null"]
    action = torch.tensor([[0.7, 0.5, 0.4, 0.5, 0.5]] * 3)
    runs = {}
    for name, overrides in {"c": quiet, "warp": [*quiet, "env.physics.backend=warp"]}.items():
        env = make_env(env_config("free", *overrides), num_envs=3, seed=2)
        runs[name] = drive(env, action, 30)[1]
    assert np.ptp(env.world.values["lag"]) > 0.02 and env.actuation is not None
    for key, tol in (("cpg_output", 1e-5), ("curvature", 1e-3), ("head_position", 1e-4)):  # measured 1e-7, 3e-5, 4e-7
        diff = (runs["c"][key] - runs["warp"][key]).abs().max()
        assert diff < tol, (key, float(diff))
    assert runs["c"]["head_position"][:, -1].sub(runs["c"]["head_position"][:, 0]).norm(dim=-1).min() > 0.01  # moving

    noisy = [make_env(env_config("free", "env.physics.backend=warp"), num_envs=2, seed=s) for s in (4, 4, 5)]
    heads = [drive(env, action[:2], 5)[1]["head_position"] for env in noisy]
    assert torch.equal(heads[0], heads[1]) and not torch.equal(heads[0], heads[2])


@needs_warp
def test_a_warp_env_step_keeps_its_state_on_the_device_and_reads_nothing_back(env_config, monkeypatch):
    """On warp the rules run on torch tensors where the physics runs (snakerl.env.arrays): the env's state and
    outputs are tensors on its device, and between the pool checks a step reads no device array and no tensor's
    value back to the host (each such read makes a GPU wait)."""
    import warp as wp

    from snakerl.robot.warp_batch import POOL_CHECK_EVERY

    env = make_env(env_config("train", "env.physics.backend=warp"), num_envs=3, seed=0)
    td = env.reset()
    assert env.on_device and all(isinstance(a, torch.Tensor) for a in (env.position, env.obstacles, env.task.goal))
    action = torch.tensor([[0.7, 0.5, 0.4, 0.5, 0.5]] * 3)

    def read_back(*args, **kwargs):
        raise AssertionError("a step read a value back to the host")

    for owner, name in ((wp.array, "numpy"), (torch.Tensor, "item"), (torch.Tensor, "tolist"),
                        (torch.Tensor, "__bool__"), (torch.Tensor, "numpy"), (torch.Tensor, "cpu")):
        monkeypatch.setattr(owner, name, read_back)
    for _ in range(POOL_CHECK_EVERY - 1):
        td = env._step(td.set("action", action))
    monkeypatch.undo()
    assert td["goal"].device == env.device and td["goal"].dtype == torch.float32 and td["failure"].dtype == torch.int64
    assert (td["head_position"] != 0).all() and env.divergence_count == 0
