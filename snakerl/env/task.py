"""Goal-reaching tasks: goals, obstacle fields and the episode rules of Section IV-A, batched in numpy.

A task is one goal. It succeeds when the head enters the accepting circle of the current level, and fails
by starvation (jammed for ``starvation_time``, after ``jam_time`` of being stuck) or by missing (velocity
along the goal direction negative for more than ``missing_steps`` steps). Either way a new goal, and a new
obstacle field between the snake and that goal, is sampled from the snake's current pose; the episode itself
ends only on its step budget.

"Stuck", the paper's "head joint is jammed and its linear velocity stays lower than v0 over 300 ms", is read
as: the head touched an obstacle within the last ``jam_time`` and the centre-of-mass velocity along the goal
direction, averaged over the last ``jam_time + starvation_time``, is below v0. The paper's "linear velocity" is
the one along the goal direction (its missing rule says so), and an undulating body's velocity swings within
every gait cycle, so it is averaged over the time a jam takes to starve; the head's contact flickers with the
same wave, so a touch counts for ``jam_time``. A wedged snake whose wave keeps it swinging in place starves
under this reading. Two instantaneous readings (head contact with centre-of-mass speed, or with goal-direction
velocity, below v0 on the same step) were measured beside it and retired (docs/research_log.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from snakerl.arenas import LAYOUTS
from snakerl.config import EnvConfig

FAILURE_NONE, FAILURE_STARVATION, FAILURE_MISSED = 0, 1, 2


def wrap_angle(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def obstacle_field(cfg: EnvConfig, start: np.ndarray, goal: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Obstacle centres [N, posts, 2]: the layout's posts (snakerl.arenas), its field centred at
    ``field_position`` of the start-goal segment and turned along it; each coordinate gets N(0, noise_std) noise
    clipped to +-noise_clip."""
    ob = cfg.obstacles
    local = LAYOUTS[ob.layout].place(ob, start.shape[0], rng)  # (along, across)
    direction = goal - start
    direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
    normal = np.stack((-direction[:, 1], direction[:, 0]), axis=-1)
    centre = start + ob.field_position * (goal - start)
    points = centre[:, None] + local[..., :1] * direction[:, None] + local[..., 1:] * normal[:, None]
    noise = np.clip(ob.noise_std * rng.standard_normal(points.shape), -ob.noise_clip, ob.noise_clip)
    return points + noise


@dataclass
class TaskState:
    """Per-snake bookkeeping of the current task."""

    goal: np.ndarray  # [N, 2]
    level: np.ndarray  # [N] curriculum level (index into accept_radii)
    jam_timer: np.ndarray  # s stuck
    miss_count: np.ndarray  # consecutive steps moving away from the goal
    steps: np.ndarray  # steps in this episode
    since_contact: np.ndarray  # control steps since the head last touched an obstacle
    goal_speed_history: np.ndarray  # [N, window] goal-direction velocities of this task's last steps (ring)
    goal_speed_count: np.ndarray  # entries written to the ring in this task

    @classmethod
    def zeros(cls, n: int, level: int, window: int) -> "TaskState":
        never = np.full(n, np.iinfo(np.int64).max // 2)
        """``window``: :func:`gait_window_steps` of the config whose rules will advance this state."""
        return cls(np.zeros((n, 2)), np.full(n, level), np.zeros(n), np.zeros(n, dtype=np.int64),
                   np.zeros(n, dtype=np.int64), never, np.zeros((n, window)), np.zeros(n, dtype=np.int64))

    def new_task(self, mask: np.ndarray) -> None:
        """Clear the timers and the goal-speed history of the snakes in ``mask`` (their goal changed)."""
        self.jam_timer[mask] = 0.0
        self.miss_count[mask] = 0
        self.since_contact[mask] = np.iinfo(np.int64).max // 2
        self.goal_speed_history[mask] = 0.0
        self.goal_speed_count[mask] = 0

    def mean_goal_speed(self) -> np.ndarray:
        """Mean of the ring over the entries this task has written (at most its window)."""
        filled = np.minimum(self.goal_speed_count, self.goal_speed_history.shape[1])
        return self.goal_speed_history.sum(axis=1) / np.maximum(filled, 1)


def gait_window_steps(cfg: EnvConfig) -> int:
    """Control steps over which the jam rule averages the goal-direction velocity: jam_time + starvation_time."""
    return max(1, round((cfg.jam.jam_time + cfg.jam.starvation_time) / cfg.control_dt))


def sample_goals(cfg: EnvConfig, position: np.ndarray, heading: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Goals at ``goal.distance`` with a deviation angle U(min, max) to either side of the heading."""
    g = cfg.goal
    n = position.shape[0]
    angle = np.deg2rad(rng.uniform(g.angle_min_deg, g.angle_max_deg, n)) * rng.choice((-1.0, 1.0), n)
    direction = heading + angle
    return position + g.distance * np.stack((np.cos(direction), np.sin(direction)), axis=-1)


def update_rules(cfg: EnvConfig, task: TaskState, head_contact: np.ndarray, goal_speed: np.ndarray,
                 reached: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Advance the jam/starvation/missing timers one control step; ``goal_speed`` is the centre of mass's
    goal-direction velocity. Returns (jammed, failure code)."""
    dt, jam = cfg.control_dt, cfg.jam
    task.since_contact = np.where(head_contact, 0, task.since_contact + 1)
    ring = task.goal_speed_history
    ring[np.arange(ring.shape[0]), task.goal_speed_count % ring.shape[1]] = goal_speed
    task.goal_speed_count += 1
    touched = task.since_contact < max(1, round(jam.jam_time / dt))
    stuck = touched & (task.mean_goal_speed() < jam.v0)
    task.jam_timer = np.where(stuck, task.jam_timer + dt, 0.0)
    jammed = task.jam_timer >= jam.jam_time - 1e-9
    jammed_for = np.where(jammed, task.jam_timer - jam.jam_time, 0.0)  # time spent jammed so far
    task.miss_count = np.where(goal_speed < 0, task.miss_count + 1, 0)
    failure = np.full(goal_speed.shape, FAILURE_NONE)
    failure[task.miss_count > jam.missing_steps] = FAILURE_MISSED
    failure[jammed_for >= jam.starvation_time - 1e-9] = FAILURE_STARVATION
    failure[reached] = FAILURE_NONE
    return jammed, failure
