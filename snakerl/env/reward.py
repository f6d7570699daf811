"""The shared artificial-potential-field reward of Section III-D, batched in numpy or torch (snakerl.env.arrays).

R = w_goal R_goal + w_att R_att + w_rep R_rep, with R_att = v . F_att, R_rep = v . F_rep (FIRAS) and
R_goal = cos(theta_g) sum_k 1/l_k 1(rho_g < l_k) over the accepting radii up to the current level.
Further terms register in ``REWARD_TERMS`` (a function of :class:`RewardInputs`, per snake) and join the sum with
the weight ``env.reward.terms.<name>`` gives; the env reports each as ``r_<name>``. The obstacle distance rho_i is
measured from the head to the cylinder's surface, so the field grows as the
head nears contact instead of at the cylinder's axis.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from snakerl.config import RewardConfig
from snakerl.env.arrays import namespace
from snakerl.registry import Registry

MIN_RHO = 0.005  # m: the FIRAS field is capped at this surface distance so contact gives a finite cost


@dataclass(frozen=True)
class RewardInputs:
    """What a reward term may read at the end of a control step, one row per snake (float64: numpy on the C engine,
    torch on a device's physics)."""

    position: np.ndarray  # [N, 2] head
    velocity: np.ndarray  # [N, 2] centre of mass, over the control window
    goal: np.ndarray  # [N, 2]
    obstacles: np.ndarray  # [N, posts, 2] centres
    rho: np.ndarray  # [N] head-goal distance
    theta: np.ndarray  # [N] goal bearing in the head frame
    reached: np.ndarray  # [N] bool
    tonic_input: np.ndarray  # [N, n] the CPG's tonic inputs u_e held this step
    touch: np.ndarray  # [N, 4 (n + 1)] the touch sensors, window means


REWARD_TERMS: Registry[Callable[[RewardInputs], np.ndarray]] = Registry("env.reward.terms")


def attractive_force(p, goal, k_att: float):
    return -k_att * (p - goal)


def repulsive_force(p, obstacles, radius: float, k_rep: float, rho_0: float):
    """Sum of FIRAS forces on points p [N, 2] from obstacles [N, M, 2]; pushes away from each obstacle."""
    xp = namespace(p)
    if obstacles.shape[1] == 0:
        return xp.zeros_like(p)
    diff = p[:, None, :] - obstacles
    centre = xp.linalg.vector_norm(diff, axis=-1)
    rho = xp.maximum(centre - radius, MIN_RHO)
    gain = xp.where(rho <= rho_0, k_rep * (1.0 / rho - 1.0 / rho_0) / rho**2, 0.0)
    return xp.sum(gain[..., None] * diff / xp.maximum(centre, 1e-9)[..., None], axis=1)


def goal_reward(rho_g, theta_g, radii, level):
    """cos(theta_g) * sum over k <= level of 1/l_k where rho_g < l_k."""
    xp = namespace(rho_g)
    k = xp.arange(radii.shape[0], device=getattr(radii, "device", None))
    inside = (rho_g[:, None] < radii[None, :]) & (k[None, :] <= level[:, None])
    return xp.cos(theta_g) * xp.sum(inside / radii[None, :], axis=1)


def apf_reward(cfg: RewardConfig, p, v, goal, obstacles, radius, rho_g, theta_g, radii, level, reached):
    """Returns (total, r_goal, r_att, r_rep), each [N]; R_goal is paid on the step the goal is reached."""
    xp = namespace(p)
    r_att = xp.sum(v * attractive_force(p, goal, cfg.k_att), axis=1)
    r_rep = xp.sum(v * repulsive_force(p, obstacles, radius, cfg.k_rep, cfg.rho_0), axis=1)
    r_goal = xp.where(reached, goal_reward(rho_g, theta_g, radii, level), 0.0)
    total = cfg.w_goal * r_goal + cfg.w_att * r_att + cfg.w_rep * r_rep
    return total, r_goal, r_att, r_rep
