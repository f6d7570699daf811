"""Goal-reaching tasks: goals, obstacle fields and the episode rules of Section IV-A, batched over the snakes in
numpy or torch (snakerl.env.arrays: one implementation, the arrays' own namespace).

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

import math
from dataclasses import dataclass

import numpy as np

from snakerl.arenas import LAYOUTS
from snakerl.config import EnvConfig
from snakerl.env.arrays import namespace, rows_of

FAILURE_NONE, FAILURE_STARVATION, FAILURE_MISSED = 0, 1, 2
NEVER = np.iinfo(np.int64).max // 2  # "control steps since the head touched": not in this task


def wrap_angle(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def obstacle_field(cfg: EnvConfig, start, goal, rng):
    """Obstacle centres [N, posts, 2]: the layout's posts (snakerl.arenas), its field centred at
    ``field_position`` of the start-goal segment and turned along it; each coordinate gets N(0, noise_std) noise
    clipped to +-noise_clip. ``rng``: numpy's Generator, or :class:`~snakerl.env.arrays.TorchDraws` for torch
    arrays (a layout places its posts on the host, from its ``host`` generator)."""
    xp = namespace(start)
    ob = cfg.obstacles
    local = LAYOUTS[ob.layout].place(ob, start.shape[0], getattr(rng, "host", rng))  # (along, across)
    if xp is not np:
        local = xp.asarray(np.array(local), dtype=start.dtype, device=start.device)
    direction = goal - start
    direction = direction / xp.linalg.vector_norm(direction, axis=-1, keepdims=True)
    normal = xp.stack((-direction[:, 1], direction[:, 0]), axis=-1)
    centre = start + ob.field_position * (goal - start)
    points = centre[:, None] + local[..., :1] * direction[:, None] + local[..., 1:] * normal[:, None]
    noise = xp.clip(ob.noise_std * rng.standard_normal(points.shape), -ob.noise_clip, ob.noise_clip)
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
    def zeros(cls, n: int, level: int, window: int, xp=np, device=None) -> "TaskState":
        """``window``: :func:`gait_window_steps` of the config whose rules will advance this state; ``xp`` and
        ``device``: where the state lives (numpy, or torch on the physics' device)."""
        def full(shape, value, dtype):
            return xp.full(shape, value, dtype=dtype, device=device)

        f64, i64 = xp.float64, xp.int64
        return cls(full((n, 2), 0.0, f64), full((n,), level, i64), full((n,), 0.0, f64), full((n,), 0, i64),
                   full((n,), 0, i64), full((n,), NEVER, i64), full((n, window), 0.0, f64), full((n,), 0, i64))

    def new_task(self, mask) -> None:
        """Clear the timers and the goal-speed history of the snakes in ``mask`` (their goal changed)."""
        xp = namespace(mask)
        self.jam_timer = xp.where(mask, 0.0, self.jam_timer)
        self.miss_count = xp.where(mask, 0, self.miss_count)
        self.since_contact = xp.where(mask, NEVER, self.since_contact)
        self.goal_speed_history = xp.where(rows_of(mask, self.goal_speed_history), 0.0, self.goal_speed_history)
        self.goal_speed_count = xp.where(mask, 0, self.goal_speed_count)

    def mean_goal_speed(self):
        """Mean of the ring over the entries this task has written (at most its window)."""
        xp = namespace(self.goal_speed_history)
        filled = xp.minimum(self.goal_speed_count, self.goal_speed_history.shape[1])
        return xp.sum(self.goal_speed_history, axis=1) / xp.maximum(filled, 1)


def gait_window_steps(cfg: EnvConfig) -> int:
    """Control steps over which the jam rule averages the goal-direction velocity: jam_time + starvation_time."""
    return max(1, round((cfg.jam.jam_time + cfg.jam.starvation_time) / cfg.control_dt))


def sample_goals(cfg: EnvConfig, position, heading, rng):
    """Goals at ``goal.distance`` with a deviation angle U(min, max) to either side of the heading."""
    xp = namespace(position)
    g = cfg.goal
    n = position.shape[0]
    angle = rng.uniform(g.angle_min_deg, g.angle_max_deg, n) * (math.pi / 180) * rng.choice((-1.0, 1.0), n)
    direction = heading + angle
    return position + g.distance * xp.stack((xp.cos(direction), xp.sin(direction)), axis=-1)


def update_rules(cfg: EnvConfig, task: TaskState, head_contact, goal_speed, reached):
    """Advance the jam/starvation/missing timers one control step; ``goal_speed`` is the centre of mass's
    goal-direction velocity. Returns (jammed, failure code)."""
    xp = namespace(goal_speed)
    dt, jam = cfg.control_dt, cfg.jam
    task.since_contact = xp.where(head_contact, 0, task.since_contact + 1)
    ring = task.goal_speed_history
    rows = xp.arange(ring.shape[0], device=getattr(ring, "device", None))
    ring[rows, task.goal_speed_count % ring.shape[1]] = goal_speed
    task.goal_speed_count = task.goal_speed_count + 1
    touched = task.since_contact < max(1, round(jam.jam_time / dt))
    stuck = touched & (task.mean_goal_speed() < jam.v0)
    task.jam_timer = xp.where(stuck, task.jam_timer + dt, 0.0)
    jammed = task.jam_timer >= jam.jam_time - 1e-9
    jammed_for = xp.where(jammed, task.jam_timer - jam.jam_time, 0.0)  # time spent jammed so far
    task.miss_count = xp.where(goal_speed < 0, task.miss_count + 1, 0)
    failure = xp.where(task.miss_count > jam.missing_steps, FAILURE_MISSED, FAILURE_NONE)
    failure = xp.where(jammed_for >= jam.starvation_time - 1e-9, FAILURE_STARVATION, failure)
    failure = xp.where(reached, FAILURE_NONE, failure)
    return jammed, failure
