"""Goal-reaching tasks: goals, obstacle fields and the episode rules of Section IV-A, batched in numpy.

A task is one goal. It succeeds when the head enters the accepting circle of the current level, and fails
by starvation (jammed for ``starvation_time``; jammed = head in contact and speed below v0 for ``jam_time``)
or by missing (velocity along the goal direction negative for more than ``missing_steps`` steps). Either
way a new goal, and a new obstacle field between the snake and that goal, is sampled from the snake's
current pose; the episode itself ends only on its step budget.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from snakerl.config import EnvConfig

FAILURE_NONE, FAILURE_STARVATION, FAILURE_MISSED = 0, 1, 2


def wrap_angle(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def obstacle_field(cfg: EnvConfig, start: np.ndarray, goal: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Obstacle centres [N, rows*cols, 2]: a grid centred on the start-goal segment, rows across the path.

    ``spacing`` is the free gap between neighbouring cylinders (the paper's 'base distance'), so the centre
    pitch is spacing + 2 radius; each coordinate gets N(0, noise_std) noise clipped to +-noise_clip.
    """
    ob = cfg.obstacles
    pitch = ob.spacing + 2 * ob.radius
    along = (np.arange(ob.rows) - (ob.rows - 1) / 2) * pitch
    across = (np.arange(ob.cols) - (ob.cols - 1) / 2) * pitch
    grid = np.stack(np.meshgrid(along, across, indexing="ij"), axis=-1).reshape(-1, 2)  # (along, across)
    direction = goal - start
    direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
    normal = np.stack((-direction[:, 1], direction[:, 0]), axis=-1)
    centre = start + ob.field_position * (goal - start)
    points = centre[:, None] + grid[None, :, :1] * direction[:, None] + grid[None, :, 1:] * normal[:, None]
    noise = np.clip(ob.noise_std * rng.standard_normal(points.shape), -ob.noise_clip, ob.noise_clip)
    return points + noise


@dataclass
class TaskState:
    """Per-snake bookkeeping of the current task."""

    goal: np.ndarray  # [N, 2]
    level: np.ndarray  # [N] curriculum level (index into accept_radii)
    jam_timer: np.ndarray  # s with head contact and low speed
    miss_count: np.ndarray  # consecutive steps moving away from the goal
    steps: np.ndarray  # steps in this episode

    @classmethod
    def zeros(cls, n: int, level: int) -> "TaskState":
        return cls(np.zeros((n, 2)), np.full(n, level), np.zeros(n), np.zeros(n, dtype=np.int64),
                   np.zeros(n, dtype=np.int64))


def sample_goals(cfg: EnvConfig, position: np.ndarray, heading: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Goals at ``goal.distance`` with a deviation angle U(min, max) to either side of the heading."""
    g = cfg.goal
    n = position.shape[0]
    angle = np.deg2rad(rng.uniform(g.angle_min_deg, g.angle_max_deg, n)) * rng.choice((-1.0, 1.0), n)
    direction = heading + angle
    return position + g.distance * np.stack((np.cos(direction), np.sin(direction)), axis=-1)


def update_rules(cfg: EnvConfig, task: TaskState, head_contact: np.ndarray, speed: np.ndarray,
                 goal_speed: np.ndarray, reached: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Advance the jam/starvation/missing timers one control step; returns (jammed, failure code)."""
    dt, jam = cfg.control_dt, cfg.jam
    stuck = head_contact & (speed < jam.v0)
    task.jam_timer = np.where(stuck, task.jam_timer + dt, 0.0)
    jammed = task.jam_timer >= jam.jam_time - 1e-9
    jammed_for = np.where(jammed, task.jam_timer - jam.jam_time, 0.0)  # time spent jammed so far
    task.miss_count = np.where(goal_speed < 0, task.miss_count + 1, 0)
    failure = np.full(speed.shape, FAILURE_NONE)
    failure[task.miss_count > jam.missing_steps] = FAILURE_MISSED
    failure[jammed_for >= jam.starvation_time - 1e-9] = FAILURE_STARVATION
    failure[reached] = FAILURE_NONE
    return jammed, failure
