"""N snakes stepped together through ``mujoco.rollout`` (C++ threads, no GIL).

Each snake lives in its own world: the batch holds one full-physics state vector per snake plus its
obstacle (mocap) positions, which travel in the rollout's control vector, so obstacles move at a reset
without recompiling the model.
"""

from __future__ import annotations

import mujoco
import mujoco.rollout
import numpy as np

from snakerl.robot.builder import PARKED, SnakeModel

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS
CONTROL_SPEC = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_MOCAP_POS
QVEL_LIMIT = 200.0  # |qvel| above this (m/s or rad/s) counts as a divergence


class BatchPhysics:
    """States [N, nstate] and obstacle positions [N, n_obstacles, 3] of N snakes."""

    def __init__(self, snake: SnakeModel, num_envs: int, num_threads: int):
        self.snake = snake
        self.model = snake.model
        self.num_envs = num_envs
        self.datas = [mujoco.MjData(self.model) for _ in range(num_threads)]
        self.rollout = mujoco.rollout.Rollout(nthread=num_threads)
        data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, data)
        self.nstate = mujoco.mj_stateSize(self.model, STATE_SPEC)
        self.initial_state = np.empty(self.nstate)
        mujoco.mj_getState(self.model, data, self.initial_state, STATE_SPEC)
        self.state = np.tile(self.initial_state, (num_envs, 1))
        self.obstacles = np.tile(PARKED, (num_envs, snake.n_obstacles, 1))
        self.qpos_slice = slice(1, 1 + self.model.nq)  # FULLPHYSICS = time, qpos, qvel, act, ...
        self.qvel_slice = slice(1 + self.model.nq, 1 + self.model.nq + self.model.nv)
        self._kin_data = data
        self._models = [self.model] * num_envs
        self._buffers: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.diverged = np.zeros(num_envs, dtype=bool)
        self.readings = self.zero_readings(num_envs)

    def zero_readings(self, count: int) -> dict[str, np.ndarray]:
        return {name: np.zeros((count, sl.stop - sl.start)) for name, sl in self.snake.sensor_slices.items()}

    def use_models(self, models: list[mujoco.MjModel]) -> None:
        """Step snake i with ``models[i]``: a copy of the snake's model whose physical values differ (domain
        randomisation, snakerl.env.randomize); its sizes must be the compiled model's."""
        self._models = list(models)

    def models_changed(self) -> None:
        """Nothing to do: every rollout reads the models as they are (mujoco_warp's batch copies them)."""

    def reset(self, mask: np.ndarray) -> None:
        self.state[mask] = self.initial_state

    @property
    def qpos(self) -> np.ndarray:
        return self.state[:, self.qpos_slice]

    @property
    def qvel(self) -> np.ndarray:
        return self.state[:, self.qvel_slice]

    def step(self, torque: np.ndarray, active: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Step every snake through torques [N, K, n]; with ``active`` [N] bool, only those snakes.

        A snake left out keeps its state (and clock) and reports zero touch, velocity and curvature; the others
        step exactly as in a full call (every snake is its own world, restored from its full physics state).

        Returns the window means of the touch sensors [N, 4(n+1)] and of the centre-of-mass velocity [N, 3],
        and the curvature (rad) at the window's end [N, n].

        Snakes whose state turns non-finite or whose velocities explode are returned in ``self.diverged``
        and left for the caller to reset. ``self.readings`` holds each registered sensor's window means.
        """
        if active is not None and not active.all():
            return self._step_some(torque, active)
        n, k = torque.shape[:2]
        if self._buffers is None or self._buffers[0].shape[1] != k:
            self._buffers = (np.empty((n, k, self.nstate)), np.empty((n, k, self.model.nsensordata)),
                             np.empty((n, k, self.model.nu + 3 * self.snake.n_obstacles)))
        states, sensors, control = self._buffers
        control[..., : self.model.nu] = torque
        control[..., self.model.nu:] = self.obstacles.reshape(n, 1, -1)
        expected_time = self.state[:, 0] + k * self.model.opt.timestep
        self.rollout.rollout(self._models, self.datas, self.state, control, control_spec=CONTROL_SPEC,
                             skip_checks=True, nstep=k, state=states, sensordata=sensors)
        self.state = states[:, -1].copy()
        # MuJoCo resets a diverged snake to its initial state inside the rollout (mjWARN_BADQACC and kin),
        # which also resets its clock: a clock that did not advance by the window marks a divergence.
        bad = np.abs(self.state[:, 0] - expected_time) > 0.5 * self.model.opt.timestep
        bad |= ~np.isfinite(self.state).all(axis=1) | (np.abs(self.qvel) > QVEL_LIMIT).any(axis=1)
        bad |= ~np.isfinite(sensors).all(axis=(1, 2))
        self.diverged = bad
        touch = sensors[:, :, self.snake.touch_slice].mean(axis=1)
        com_velocity = sensors[:, :, self.snake.com_velocity_slice].mean(axis=1)
        curvature = sensors[:, -1, self.snake.curvature_slice].copy()
        self.readings = {name: sensors[:, :, sl].mean(axis=1) for name, sl in self.snake.sensor_slices.items()}
        if bad.any():
            self.state[bad] = self.initial_state
            for out in (touch, com_velocity, curvature, *self.readings.values()):
                out[bad] = 0.0
        return touch, com_velocity, curvature

    def _step_some(self, torque: np.ndarray, active: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rows = np.flatnonzero(active)
        sub = BatchPhysics.__new__(BatchPhysics)
        sub.__dict__.update(self.__dict__)
        sub.num_envs, sub._models, sub._buffers = len(rows), [self._models[i] for i in rows], None
        sub.state, sub.obstacles = self.state[rows], self.obstacles[rows]
        parts = sub.step(torque[rows]) if len(rows) else None
        outputs = (np.zeros((self.num_envs, self.snake.touch_slice.stop - self.snake.touch_slice.start)),
                   np.zeros((self.num_envs, 3)),
                   np.zeros((self.num_envs, self.snake.curvature_slice.stop - self.snake.curvature_slice.start)))
        self.diverged = np.zeros(self.num_envs, dtype=bool)
        self.readings = self.zero_readings(self.num_envs)
        if parts is not None:
            for out, part in zip((*outputs, *self.readings.values()), (*parts, *sub.readings.values())):
                out[rows] = part
            self.state = self.state.copy()
            self.state[rows] = sub.state
            self.diverged[rows] = sub.diverged
        return outputs

    def body_positions(self, index: int) -> np.ndarray:
        """World positions [nbody, 3] of snake ``index``'s bodies (for recordings, not the hot path)."""
        d = self._kin_data
        mujoco.mj_setState(self.model, d, self.state[index], STATE_SPEC)
        d.mocap_pos[:] = self.obstacles[index]
        mujoco.mj_kinematics(self.model, d)
        return d.xpos.copy()


def record_physics_calls(env) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Make ``env.physics.step`` append each call's (start state, obstacles, torques) to the returned list, so that
    a bench can replay the same calls on a fresh :class:`BatchPhysics`; ``del env.physics.step`` undoes it."""
    calls: list = []
    step = env.physics.step

    def recording(torque, *args):
        calls.append((env.physics.state, env.physics.obstacles.copy(), torque))  # step replaces state: no copy
        return step(torque, *args)

    env.physics.step = recording
    return calls
