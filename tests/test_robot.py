"""The MuJoCo snake: it builds and steps for any link count, its wheels make friction anisotropic, and its touch
and curvature sensors read with the signs the builder documents."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from snakerl.config import EnvConfig, ObstacleConfig, RobotConfig
from snakerl.robot.builder import SENSOR_QUADRANTS, build_snake, contact_vector


def yaw(quat: np.ndarray) -> float:
    w, x, y, z = quat
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


@pytest.fixture(scope="module")
def free_snake():
    cfg = EnvConfig(obstacles=ObstacleConfig(enabled=False))
    return cfg, build_snake(cfg)


@pytest.mark.parametrize("n_links", [4, 5, 6, 8])
def test_builds_and_steps(n_links):
    """A travelling wave of full torques for 2 s keeps the state finite and the snake on its wheels."""
    snake = build_snake(EnvConfig(robot=RobotConfig(n_links=n_links)))
    m = snake.model
    assert (m.nu, len(snake.rigid_bodies)) == (n_links, n_links + 1)
    touch, curvature = snake.touch_slice, snake.curvature_slice
    assert (touch.stop - touch.start, curvature.stop - curvature.start) == (4 * (n_links + 1), n_links)
    assert max(touch.stop, curvature.stop) <= m.nsensordata
    d = mujoco.MjData(m)
    z0 = d.qpos[2]
    for k in range(200):
        d.ctrl[:] = 0.2 * np.sin(2 * np.pi * k * m.opt.timestep - np.arange(n_links))
        mujoco.mj_step(m, d)
    assert np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()
    assert abs(d.qpos[2] - z0) < 0.005
    assert np.linalg.norm(d.qpos[:2]) > 0.005  # it moved


def test_sideways_friction_exceeds_rolling(free_snake):
    """The same 1 N push (spread by mass so the snake moves as one piece) for 1 s: rolling along the body axis
    goes at least 5x as far as sliding sideways."""
    _, snake = free_snake
    m, d = snake.model, mujoco.MjData(snake.model)
    total_mass = m.body_subtreemass[snake.head_body]
    displacement = []
    for axis in (0, 1):
        mujoco.mj_resetData(m, d)
        d.xfrc_applied[1:, axis] = 1.0 * m.body_mass[1:] / total_mass
        for _ in range(100):
            mujoco.mj_step(m, d)
        displacement.append(abs(d.qpos[axis]))
    forward, sideways = displacement
    print(f"forward {forward * 1000:.1f} mm, sideways {sideways * 1000:.2f} mm")
    assert forward > 0.05
    assert sideways * 5 <= forward


# The builder's docstring: one component per diagonal pair of eq. (1). f_{2i-1} = B - C (component 0): front-right
# positive, rear-left negative; f_{2i} = D - A (component 1): rear-right positive, front-left negative. Positive is
# always a push on the body's right side (-y).
DIAGONAL = {"A": 1, "B": 0, "C": 0, "D": 1}


@pytest.mark.parametrize("quadrant", "ABCD")
def test_contact_vector_signs(quadrant):
    """A cylinder overlapping one quadrant's side of each rigid body in turn shows in that body's documented
    component with the documented sign, and nowhere else."""
    cfg = EnvConfig(obstacles=ObstacleConfig(rows=1, cols=1))
    snake = build_snake(cfg)
    m, d = snake.model, mujoco.MjData(snake.model)
    r = cfg.robot
    sx, sy = SENSOR_QUADRANTS[quadrant]
    component, sign = DIAGONAL[quadrant], (1.0 if sy < 0 else -1.0)
    for i, body in enumerate(snake.rigid_bodies):
        mujoco.mj_resetData(m, d)
        mujoco.mj_kinematics(m, d)
        centre = d.xpos[body]
        d.mocap_pos[0] = [centre[0] + sx * r.body_length / 4,
                          centre[1] + sy * (r.body_width / 2 + cfg.obstacles.radius - 0.002), 0.0]  # 2 mm deep
        mujoco.mj_forward(m, d)
        f = contact_vector(d.sensordata[snake.touch_slice]).reshape(-1, 2)
        assert np.sign(f[i, component]) == sign and abs(f[i, component]) > 0.1, (i, f[i])
        f[i, component] = 0.0
        assert np.abs(f).max() == 0.0, (i, f)


@pytest.mark.parametrize("link", range(4))
@pytest.mark.parametrize("torque", [0.1, -0.1, 0.0])
def test_curvature_sign(free_snake, link, torque):
    """A constant tendon torque bends the link with kappa of the torque's sign; kappa L is the yaw of the rear
    rigid body relative to the front one, and a positive kappa bows the link out toward +y (the inflated left
    chamber on the convex side). No torque: kappa = 0."""
    cfg, snake = free_snake
    m, d = snake.model, mujoco.MjData(snake.model)
    d.ctrl[link] = torque
    for _ in range(300):
        mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    kappa = d.sensordata[snake.curvature_slice] / cfg.robot.link_length
    if torque == 0.0:
        assert np.abs(kappa).max() < 1e-6
        return
    assert np.sign(kappa[link]) == np.sign(torque) and abs(kappa[link]) > 1.0, kappa
    front, rear = snake.rigid_bodies[link], snake.rigid_bodies[link + 1]
    relative_yaw = yaw(d.xquat[rear]) - yaw(d.xquat[front])
    assert relative_yaw == pytest.approx(kappa[link] * cfg.robot.link_length, abs=1e-6)
    per_link = cfg.robot.segments_per_link
    middle = d.xpos[snake.link_bodies[per_link * link + per_link // 2]]  # a joint inside the link
    chord = (d.xpos[front] + d.xpos[rear]) / 2
    bow = d.xmat[front].reshape(3, 3).T @ (middle - chord)
    assert np.sign(bow[1]) == np.sign(torque)


def test_contact_vector_and_heading_in_torch_follow_numpy():
    """Eq. (1)'s contact vector and the mean-yaw heading on torch tensors (snakerl.env.arrays) equal numpy's."""
    import torch

    from snakerl.env.snake_env import heading_of

    rng = np.random.default_rng(0)
    touch, qpos, bend = rng.random((8, 20)), rng.normal(size=(8, 30)), rng.normal(0, 0.3, (8, 4))
    np.testing.assert_array_equal(contact_vector(torch.from_numpy(touch)).numpy(), contact_vector(touch))
    np.testing.assert_allclose(heading_of(torch.from_numpy(qpos), torch.from_numpy(bend)).numpy(),
                               heading_of(qpos, bend), atol=1e-12)
