"""Rerun recordings of one snake of a SnakeEnv batch, on the ``sim_time`` timeline (seconds).

Entities (links numbered 1..n and rigid bodies 0..n, head first, as in ``snakerl.robot.builder``):

- ``snake/body``: line strip through the chain of rigid bodies and link segments; ``snake/bodies``: the
  rigid bodies as boxes along the chain.
- ``obstacles``: the cylinders, re-logged when a new task moves them (absent without obstacles).
- ``goal`` and ``goal/accepting_circle``: the goal and the accepting circle of the current level.
- ``contact/forces``: f as arrows on each rigid body's front (f_{2i-1}) and rear (f_{2i}) half, ending at the
  pushed side and pointing into the body (positive f: pushed on the right), of length
  ``ARROW_LENGTH * tanh(|f| / contact_scale)``; ``contact/f/f_j``: f as scalars.
- ``cpg/psi/link_i``, ``cpg/tonic/link_i``, ``cpg/kf``, ``snake/curvature/link_i``, ``reward/total|goal|att|rep``,
  ``flags/event|jammed|goal_reached|failure`` (failure: 0 none, 1 starvation, 2 missed).
- ``world/<name>``: the snake's randomised world (``env.randomize``), one scalar per parameter (per link for
  ``link_mass``), drawn at each of its resets.

Further per-step series (a policy's outputs) go through :meth:`TrajectoryRecorder.log_scalars`, or through
``extra_keys`` of :func:`record_rollout`; ``extra_views`` gives them plots in the default blueprint.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from tqdm import tqdm

from snakerl.config import ConfigError
from snakerl.env.arrays import to_numpy
from snakerl.env.randomize import WORLD_KEYS

ARROW_LENGTH = 0.1  # m, drawn length of a saturated contact force
CIRCLE_POINTS = 65
SERIES = (("cpg_output", "cpg/psi"), ("tonic_input", "cpg/tonic"), ("kf", "cpg/kf"), ("curvature", "snake/curvature"),
          ("reward", "reward/total"), ("r_goal", "reward/goal"), ("r_att", "reward/att"), ("r_rep", "reward/rep"),
          ("event", "flags/event"), ("jammed", "flags/jammed"),
          ("goal_reached", "flags/goal_reached"),
          ("failure", "flags/failure"))


def _numpy(value) -> np.ndarray:
    return np.asarray(torch.as_tensor(value).detach().cpu(), dtype=np.float64)


def _circle(centre: np.ndarray, radius: float) -> np.ndarray:
    angle = np.linspace(0.0, 2 * np.pi, CIRCLE_POINTS)
    return np.stack((centre[0] + radius * np.cos(angle), centre[1] + radius * np.sin(angle),
                     np.zeros_like(angle)), axis=-1)


class TrajectoryRecorder:
    """Logs snake ``index`` of ``env`` to a .rrd file; use as a context manager or call :meth:`close`."""

    def __init__(self, path: str | Path, env, index: int = 0, extra_views: Sequence[str] = ()):
        self.env, self.index = env, index
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        snake, robot = env.snake, env.cfg.robot
        s = robot.segments_per_link
        self.chain = [b for i, body in enumerate(snake.rigid_bodies)
                      for b in (body, *snake.link_bodies[i * s:(i + 1) * s])]
        self.rigid_rows = [self.chain.index(b) for b in snake.rigid_bodies]
        self.half_size = np.array([robot.body_length, robot.body_width, robot.body_height]) / 2
        self.link_labels = [f"link_{i}" for i in range(1, env.n + 1)]
        self.obstacle_shape = None
        if snake.n_obstacles:
            geom = snake.model.body_geomadr[snake.model.body("obstacle0").id]
            self.obstacle_shape = snake.model.geom_size[geom][:2].copy()  # radius, half height
        self._shown_obstacles: np.ndarray | None = None
        self._shown_goal: tuple[float, ...] = ()
        self.rec = rr.RecordingStream("snakerl")
        self.rec.save(self.path, default_blueprint=self._blueprint(extra_views))
        self.rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

    def _blueprint(self, extra_views: Sequence[str]) -> rrb.Blueprint:
        scene = rrb.Spatial3DView(name="scene", origin="/",
                                  contents=["snake/body", "snake/bodies", "obstacles", "goal/**", "contact/forces"])
        origins = ["cpg/psi", "cpg/tonic", "cpg/kf", "snake/curvature", "contact/f", "reward", "flags", *extra_views,
                   *(["world"] if self.env.cfg.randomize.enabled else [])]
        plots = rrb.Tabs(*(rrb.TimeSeriesView(name=o, origin=o) for o in origins))
        return rrb.Blueprint(rrb.Horizontal(scene, plots, column_shares=[3, 2]), collapse_panels=True)

    def __enter__(self) -> "TrajectoryRecorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Flush and finish the file."""
        self.rec.flush()
        self.rec.disconnect()

    def log_scalars(self, path: str, value, labels: Sequence[str] | None = None) -> None:
        """Log this snake's row of a batched value [N, ...] as ``path`` (one value) or ``path/<label>`` each.

        ``labels`` default to ``0, 1, ...``; :attr:`link_labels` gives ``link_1..link_n``.
        """
        row = _numpy(value)[self.index].reshape(-1)
        if row.size == 1:
            self.rec.log(path, rr.Scalars(row[0]))
            return
        for label, v in zip(labels or [str(j) for j in range(row.size)], row):
            self.rec.log(f"{path}/{label}", rr.Scalars(v))

    def log_step(self, data: TensorDictBase, time: float, extra: Mapping[str, object] | None = None) -> None:
        """Log the env's current scene and the step outputs ``data`` (a reset or ``td["next"]``) at ``time`` s.

        ``extra`` maps entity paths to further batched values, logged with :meth:`log_scalars`.
        """
        self.rec.set_time("sim_time", duration=time)
        bodies, forward = self._log_scene()
        if "contact_force" in data.keys():
            f = data["contact_force"]
            self.log_scalars("contact/f", f, [f"f_{j}" for j in range(1, f.shape[-1] + 1)])
            self._log_contacts(_numpy(f)[self.index], bodies, forward)
        for key, path in SERIES:
            if key in data.keys():
                self.log_scalars(path, data[key], self.link_labels)
        for name, key in WORLD_KEYS.items():
            if key in data.keys():
                self.log_scalars(f"world/{name}", data[key], self.link_labels)
        for path, value in (extra or {}).items():
            self.log_scalars(path, value)

    def _log_scene(self) -> tuple[np.ndarray, np.ndarray]:
        """Log bodies, obstacles and goal; returns the rigid bodies' positions and unit forward directions."""
        env, i = self.env, self.index
        points = env.physics.body_positions(i)[self.chain]
        bodies = points[self.rigid_rows]
        # a body's forward direction: from the chain point behind it (exact but for the tail, which has none
        # behind and uses the one ahead)
        behind = np.array([points[r + 1] if r + 1 < len(points) else 2 * points[r] - points[r - 1]
                           for r in self.rigid_rows])
        forward = bodies - behind
        forward /= np.maximum(np.linalg.norm(forward, axis=1, keepdims=True), 1e-9)
        yaw = np.arctan2(forward[:, 1], forward[:, 0])
        quaternions = np.stack((np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2), np.cos(yaw / 2)), axis=-1)
        self.rec.log("snake/body", rr.LineStrips3D([points], colors=[(77, 153, 230)], radii=0.005))
        self.rec.log("snake/bodies", rr.Boxes3D(centers=bodies, half_sizes=self.half_size, quaternions=quaternions,
                                                colors=[(217, 115, 51)], fill_mode="solid"))
        obstacles = to_numpy(env.obstacles[i])
        if self.obstacle_shape is not None and not np.array_equal(self._shown_obstacles, obstacles):
            self._shown_obstacles = obstacles
            radius, half = self.obstacle_shape
            centres = np.concatenate((self._shown_obstacles, np.full((len(self._shown_obstacles), 1), half)), axis=1)
            self.rec.log("obstacles", rr.Cylinders3D(centers=centres, lengths=2 * half, radii=radius,
                                                     colors=[(128, 128, 128)], fill_mode="solid"))
        goal, radius = to_numpy(env.task.goal[i]), float(env.radii[env.task.level[i]])
        if self._shown_goal != (*goal, radius):
            self._shown_goal = (*goal, radius)
            self.rec.log("goal", rr.Points3D([[goal[0], goal[1], 0.0]], radii=0.02, colors=[(40, 180, 60)]))
            self.rec.log("goal/accepting_circle", rr.LineStrips3D([_circle(goal, radius)], radii=0.004,
                                                                  colors=[(40, 180, 60)]))
        return bodies, forward

    def _log_contacts(self, f: np.ndarray, bodies: np.ndarray, forward: np.ndarray) -> None:
        """Arrows for f [2 (n+1)] on the front and rear halves of the rigid bodies at ``bodies``."""
        length, width = 2 * self.half_size[:2]
        right = np.stack((forward[:, 1], -forward[:, 0], np.zeros(len(forward))), axis=-1)
        halves = np.stack((bodies + forward * length / 4, bodies - forward * length / 4), axis=1)
        f = f.reshape(-1, 2)
        side = np.sign(f)[..., None] * right[:, None]  # the pushed side's unit vector
        tips = halves + side * width / 2
        vectors = -side * ARROW_LENGTH * np.tanh(np.abs(f) / self.env.cfg.contact_scale)[..., None]
        pushed = f.reshape(-1) != 0
        self.rec.log("contact/forces", rr.Arrows3D(origins=(tips - vectors).reshape(-1, 3)[pushed],
                                                   vectors=vectors.reshape(-1, 3)[pushed], radii=0.003,
                                                   colors=[(220, 40, 40)]))


def open_loop_gait(env, tonic: float = 0.5, kf: float | None = None) -> Callable[[TensorDictBase], TensorDictBase]:
    """Policy writing a constant CPG action: tonic input ``tonic`` on every link, K_f (default mid-range)."""
    c = env.cfg.cpg
    if env.cfg.actuation != "cpg":
        raise ConfigError(f"env.actuation={env.cfg.actuation!r} is invalid: allowed cpg (the open-loop gait drives "
                          "the CPG)")
    kf = (c.kf_min + c.kf_max) / 2 if kf is None else kf
    action = torch.tensor([tonic] * env.n + [kf], dtype=torch.float32).expand(*env.batch_size, env.n + 1)

    def policy(td: TensorDictBase) -> TensorDictBase:
        td["action"] = action.clone()
        return td

    return policy


def record_rollout(env, policy_fn: Callable[[TensorDictBase], TensorDictBase], recorder: TrajectoryRecorder,
                   steps: int, extra_keys: Mapping[str, NestedKey] | None = None) -> None:
    """Reset ``env``, then roll ``policy_fn`` (writes ``action``) for ``steps`` control steps into ``recorder``.

    ``extra_keys`` maps entity paths to keys the policy writes into the step's tensordict (e.g. an option
    index), logged as scalars each step. Episodes that end are reset and the recording goes on.
    """
    dt = env.cfg.control_dt
    td = env.reset()
    recorder.log_step(td, 0.0)
    for k in tqdm(range(1, steps + 1), desc="recording", unit="step", dynamic_ncols=True, mininterval=1.0):
        td = env.step(policy_fn(td))
        recorder.log_step(td["next"], k * dt, {path: td[key] for path, key in (extra_keys or {}).items()})
        td = env.maybe_reset(env.step_mdp(td))
