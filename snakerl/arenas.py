"""Obstacle layouts: where a task's posts stand, registered under the name ``env.obstacles.layout`` gives.

A layout says how many posts it has (fixed per scenario: the model holds that many mocap posts) and places them
in the task's frame, (along the start-goal line, across it) relative to the field centre, for a batch of tasks.
:func:`snakerl.env.task.obstacle_field` maps them onto each task's start-goal segment and adds the coordinate
noise. A new layout is one function pair registered here (or from any module imported before the env is built)
and its settings in a scenario YAML.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from snakerl.config import ConfigError, ObstacleConfig
from snakerl.registry import Registry


@dataclass(frozen=True)
class Layout:
    count: Callable[[ObstacleConfig], int]
    place: Callable[[ObstacleConfig, int, np.random.Generator], np.ndarray]  # -> [tasks, count, 2]


LAYOUTS: Registry[Layout] = Registry("env.obstacles.layout")


def obstacle_count(ob: ObstacleConfig) -> int:
    return LAYOUTS[ob.layout].count(ob) if ob.enabled else 0


def field_name(ob: ObstacleConfig) -> str:
    """A short name of the field for tables and file names: ``5x6`` for the paper's grids, else the layout's
    name with its post count (``random_posts12``), ``free`` without posts."""
    if not ob.enabled:
        return "free"
    return f"{ob.rows}x{ob.cols}" if ob.layout == "grid" else f"{ob.layout}{obstacle_count(ob)}"


def _grid_count(ob: ObstacleConfig) -> int:
    return ob.rows * ob.cols


def _grid(ob: ObstacleConfig, tasks: int, rng: np.random.Generator) -> np.ndarray:
    """``rows`` across the path, one behind the other along it, ``cols`` posts in each: the paper's field.
    ``spacing`` is the free gap between neighbouring cylinders across the path (the paper's 'base distance'),
    ``row_spacing`` the one along it (null: the same)."""
    along_pitch = (ob.spacing if ob.row_spacing is None else ob.row_spacing) + 2 * ob.radius
    across_pitch = ob.spacing + 2 * ob.radius
    along = (np.arange(ob.rows) - (ob.rows - 1) / 2) * along_pitch
    across = (np.arange(ob.cols) - (ob.cols - 1) / 2) * across_pitch
    grid = np.stack(np.meshgrid(along, across, indexing="ij"), axis=-1).reshape(-1, 2)
    return np.broadcast_to(grid, (tasks, *grid.shape))


def _random_posts(ob: ObstacleConfig, tasks: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` posts drawn uniformly in a ``extent`` = [along, across] rectangle, redrawn until every two
    are at least ``min_gap`` apart surface to surface (so the snake, narrower than the gap, can pass). Each try
    draws one post for every task still short of posts, so a batch of tasks costs about as many tries as one."""
    half = np.asarray(ob.extent, dtype=np.float64) / 2
    min_centres = ob.min_gap + 2 * ob.radius
    out = np.full((tasks, ob.count, 2), np.nan)  # a post not yet placed is NaN, which is never too close
    placed = np.zeros(tasks, dtype=np.int64)
    for _ in range(ob.count * 1000):
        short = np.flatnonzero(placed < ob.count)
        if not short.size:
            return out
        p = rng.uniform(-half, half, (short.size, 2))
        fits = ~(np.linalg.norm(out[short] - p[:, None], axis=-1) < min_centres).any(axis=1)
        rows = short[fits]
        out[rows, placed[rows]] = p[fits]
        placed[rows] += 1
    raise ConfigError(f"env.obstacles.count={ob.count} is invalid: allowed a count that fits "
                      f"env.obstacles.extent={list(ob.extent)} with env.obstacles.min_gap={ob.min_gap}")


def _corridor_count(ob: ObstacleConfig) -> int:
    return 2 * ob.rows


def _corridor(ob: ObstacleConfig, tasks: int, rng: np.random.Generator) -> np.ndarray:
    """Two walls of ``rows`` posts each along the path, ``width`` of free space between them, ``spacing`` the
    gap between neighbouring posts of a wall."""
    along = (np.arange(ob.rows) - (ob.rows - 1) / 2) * (ob.spacing + 2 * ob.radius)
    offset = ob.width / 2 + ob.radius
    walls = np.concatenate([np.stack((along, np.full(ob.rows, side * offset)), axis=-1) for side in (-1, 1)])
    return np.broadcast_to(walls, (tasks, *walls.shape))


LAYOUTS.register("grid", Layout(_grid_count, _grid))
LAYOUTS.register("random_posts", Layout(lambda ob: ob.count, _random_posts))
LAYOUTS.register("corridor", Layout(_corridor_count, _corridor))
