"""The APF reward of Section III-D: attraction to the goal, FIRAS repulsion within rho_0 of a cylinder's surface,
and the goal bonus paid on the step a goal is reached."""

from __future__ import annotations

import numpy as np
import pytest

from snakerl.config import RewardConfig
from snakerl.env.reward import apf_reward

RADII = np.array([0.3, 0.2, 0.1])
RADIUS = 0.02  # cylinder radius


def reward(v, goal=(1.0, 0.5), obstacles=(), rho_g=1.0, theta_g=0.0, level=0, reached=False, cfg=RewardConfig()):
    """apf_reward for one head at the origin moving with velocity v."""
    p = np.zeros((1, 2))
    obstacles = np.asarray(obstacles, dtype=float).reshape(1, -1, 2)
    total, r_goal, r_att, r_rep = apf_reward(cfg, p, np.asarray([v], dtype=float), np.asarray([goal], dtype=float),
                                             obstacles, RADIUS, np.array([rho_g]), np.array([theta_g]), RADII,
                                             np.array([level]), np.array([reached]))
    return total[0], r_goal[0], r_att[0], r_rep[0]


def test_attraction_rewards_moving_toward_the_goal():
    toward = np.array([1.0, 0.5]) / np.hypot(1.0, 0.5) * 0.1
    assert reward(toward)[2] > 0
    assert reward(-toward)[2] < 0
    assert reward([-0.05, 0.1])[2] == pytest.approx(0.0)  # across the goal direction
    assert reward(toward)[2] == pytest.approx(0.1 * np.hypot(1.0, 0.5))  # v . k_att (goal - p)


@pytest.mark.parametrize("surface", [0.005, 0.02, 0.05])
def test_repulsion_punishes_approaching_an_obstacle(surface):
    """An obstacle ahead within rho_0 (0.06 m) of its surface: moving into it costs, moving away pays, with the
    FIRAS magnitude k_rep (1/rho - 1/rho_0) / rho^2 per unit speed."""
    cfg = RewardConfig()
    obstacle = [[RADIUS + surface, 0.0]]
    into, away = reward([0.1, 0.0], obstacles=obstacle)[3], reward([-0.1, 0.0], obstacles=obstacle)[3]
    assert into < 0 < away
    expected = 0.1 * cfg.k_rep * (1 / surface - 1 / cfg.rho_0) / surface**2
    assert away == pytest.approx(expected) and into == pytest.approx(-expected)


def test_repulsion_grows_toward_contact_and_vanishes_beyond_rho_0():
    cfg = RewardConfig()
    costs = [-reward([0.1, 0.0], obstacles=[[RADIUS + s, 0.0]])[3] for s in (0.05, 0.03, 0.01, 0.005)]
    assert np.all(np.diff(costs) > 0)
    for surface in (cfg.rho_0 + 1e-4, 0.2):
        assert reward([0.1, 0.0], obstacles=[[RADIUS + surface, 0.0]])[3] == 0.0
    assert reward([0.1, 0.0])[3] == 0.0  # no obstacles


@pytest.mark.parametrize("rho_g, level, levels_inside", [
    (0.25, 2, [0.3]),
    (0.15, 2, [0.3, 0.2]),
    (0.05, 2, [0.3, 0.2, 0.1]),
    (0.05, 0, [0.3]),  # radii smaller than the current level's do not count yet
    (0.15, 1, [0.3, 0.2]),
])
@pytest.mark.parametrize("theta_g", [0.0, np.pi / 3, np.pi])
def test_goal_bonus(rho_g, level, levels_inside, theta_g):
    """R_goal = cos(theta_g) sum 1/l_k over the levels up to the current one whose circle holds the head, and only
    on the step the goal is reached."""
    expected = np.cos(theta_g) * sum(1 / r for r in levels_inside)
    assert reward([0.0, 0.0], rho_g=rho_g, theta_g=theta_g, level=level, reached=True)[1] == pytest.approx(expected)
    assert reward([0.0, 0.0], rho_g=rho_g, theta_g=theta_g, level=level, reached=False)[1] == 0.0


def test_total_is_the_weighted_sum():
    cfg = RewardConfig(w_goal=2.0, w_att=0.5, w_rep=3.0)
    total, r_goal, r_att, r_rep = reward([0.1, 0.02], obstacles=[[0.05, 0.01]], rho_g=0.15, level=2, reached=True,
                                         cfg=cfg)
    assert min(abs(r_goal), abs(r_att), abs(r_rep)) > 0
    assert total == pytest.approx(2.0 * r_goal + 0.5 * r_att + 3.0 * r_rep)


def test_the_reward_in_torch_follows_numpy():
    """apf_reward on torch tensors (a device's path, snakerl.env.arrays) gives numpy's terms for random heads,
    velocities, goals and posts, some within rho_0 of a post."""
    import torch

    rng = np.random.default_rng(0)
    n = 256
    p, v, goal = rng.uniform(-1, 1, (n, 2)), rng.normal(0, 0.1, (n, 2)), rng.uniform(-1, 1, (n, 2))
    obstacles = p[:, None] + rng.uniform(-0.2, 0.2, (n, 9, 2))
    rho_g, theta_g = rng.uniform(0, 0.4, n), rng.uniform(-np.pi, np.pi, n)
    level, reached = rng.integers(0, 3, n), rng.random(n) < 0.5
    args = (p, v, goal, obstacles, RADIUS, rho_g, theta_g, RADII, level, reached)
    host = apf_reward(RewardConfig(), *args)
    device = apf_reward(RewardConfig(), *(torch.from_numpy(a) if isinstance(a, np.ndarray) else a for a in args))
    for h, d in zip(host, device):
        np.testing.assert_allclose(d.numpy(), h, rtol=1e-12, atol=1e-12)
    assert (host[3] != 0).sum() > n // 4  # the repulsion acts on many of them
