"""N snakes stepped together on mujoco_warp: one model, one data of ``nworld = N`` worlds, on a Warp device.

The same interface as :class:`snakerl.robot.batch.BatchPhysics`, so ``env.physics.backend=warp`` changes nothing
the env sees. The physics state lives on the device: a control window uploads its torques [K, N, nu] and the
obstacle (mocap) positions once, runs its K steps there (captured as one CUDA graph on a GPU), accumulates the
sensors' window means there, and brings back only what the env reads (sensors, qpos, the divergence flags).
Warp computes in float32; the sensordata layout comes from the SnakeModel's slices, as for the C engine.
"""

from __future__ import annotations

import logging
import warnings

import mujoco
import numpy as np
import warp as wp

from snakerl.robot.batch import QVEL_LIMIT, STATE_SPEC, BatchPhysics
from snakerl.robot.builder import PARKED, SnakeModel

wp.config.log_level = wp.LOG_WARNING  # no banner or per-module load lines on stdout: the CLI's output stays ours
import mujoco_warp as mjw  # noqa: E402

log = logging.getLogger(__name__)

WORLD_OVERFLOW = wp.constant(int(mjw.OverflowType.NEFC))  # one world's constraints overflowed: that world diverged
POOL_OVERFLOW = int(mjw.OverflowType.ALL) & ~WORLD_OVERFLOW  # the shared contact pool overflowed: all worlds wrong
# The model values a per-snake draw changes (snakerl.env.randomize: friction, link masses and inertias, the
# actuators' gear) and those mj_setConst derives from them; mujoco_warp reads each as field[world % rows].
PER_SNAKE_FIELDS = ("geom_friction", "body_mass", "body_inertia", "actuator_gear", "body_subtreemass",
                    "body_invweight0", "dof_invweight0", "tendon_invweight0", "actuator_acc0")


@wp.func
def _restart(w: int, qpos0: wp.array(dtype=float), qpos: wp.array2d(dtype=float), qvel: wp.array2d(dtype=float),
             warmstart: wp.array2d(dtype=float), time: wp.array(dtype=float)):
    for i in range(qpos.shape[1]):
        qpos[w, i] = qpos0[i]
    for i in range(qvel.shape[1]):
        qvel[w, i] = 0.0
        warmstart[w, i] = 0.0
    time[w] = 0.0


@wp.kernel
def _reset(mask: wp.array(dtype=int), qpos0: wp.array(dtype=float), qpos: wp.array2d(dtype=float),
           qvel: wp.array2d(dtype=float), warmstart: wp.array2d(dtype=float), time: wp.array(dtype=float)):
    w = wp.tid()
    if mask[w] != 0:
        _restart(w, qpos0, qpos, qvel, warmstart, time)


@wp.kernel
def _accumulate(sensordata: wp.array2d(dtype=float), weight: float, acc: wp.array2d(dtype=float)):
    w, i = wp.tid()
    acc[w, i] = acc[w, i] + weight * sensordata[w, i]


@wp.kernel
def _settle(active: wp.array(dtype=int), qpos0: wp.array(dtype=float), limit: float,
            saved_qpos: wp.array2d(dtype=float), saved_qvel: wp.array2d(dtype=float),
            saved_warmstart: wp.array2d(dtype=float), saved_time: wp.array(dtype=float),
            acc: wp.array2d(dtype=float), sensordata: wp.array2d(dtype=float), overflow: wp.array(dtype=int),
            qpos: wp.array2d(dtype=float), qvel: wp.array2d(dtype=float), warmstart: wp.array2d(dtype=float),
            time: wp.array(dtype=float), bad_out: wp.array(dtype=int)):
    """A held world gets its window-start state back; a diverged one restarts from the initial state."""
    w = wp.tid()
    if active[w] == 0:
        for i in range(qpos.shape[1]):
            qpos[w, i] = saved_qpos[w, i]
        for i in range(qvel.shape[1]):
            qvel[w, i] = saved_qvel[w, i]
            warmstart[w, i] = saved_warmstart[w, i]
        time[w] = saved_time[w]
        bad_out[w] = 0
        return
    bad = int(0)
    if (overflow[w] & WORLD_OVERFLOW) != 0:
        bad = 1
        overflow[w] = overflow[w] - WORLD_OVERFLOW
    for i in range(qpos.shape[1]):
        if not wp.isfinite(qpos[w, i]):
            bad = 1
    for i in range(qvel.shape[1]):
        if not wp.isfinite(qvel[w, i]) or wp.abs(qvel[w, i]) > limit:
            bad = 1
    for i in range(acc.shape[1]):
        if not wp.isfinite(acc[w, i]) or not wp.isfinite(sensordata[w, i]):
            bad = 1
    bad_out[w] = bad
    if bad != 0:
        _restart(w, qpos0, qpos, qvel, warmstart, time)


class WarpBatchPhysics:
    """States and obstacle positions [N, n_obstacles, 3] of N snakes, as BatchPhysics, on mujoco_warp.

    ``state`` [N, nstate] (MuJoCo's full-physics layout, float64) is read from and written to the device
    whole: for tests and benches, not the hot path. ``obstacles`` is a host array the env writes at task
    changes; each window uploads it.
    """

    body_positions = BatchPhysics.body_positions  # host kinematics from ``state``: the same C code path
    zero_readings = BatchPhysics.zero_readings

    def __init__(self, snake: SnakeModel, num_envs: int, device: str = "cpu", nconmax: int = 32, njmax: int = 128):
        self.snake = snake
        self.model = model = snake.model
        self.num_envs = num_envs
        self.device = wp.get_device(device)
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        self.nstate = mujoco.mj_stateSize(model, STATE_SPEC)
        if self.nstate != 1 + model.nq + model.nv:
            raise NotImplementedError("the warp backend keeps time, qpos and qvel only: this model has more state")
        self.initial_state = np.empty(self.nstate)
        mujoco.mj_getState(model, data, self.initial_state, STATE_SPEC)
        self.qpos_slice = slice(1, 1 + model.nq)
        self.qvel_slice = slice(1 + model.nq, 1 + model.nq + model.nv)
        self.obstacles = np.tile(PARKED, (num_envs, snake.n_obstacles, 1))
        self.diverged = np.zeros(num_envs, dtype=bool)
        self.readings = self.zero_readings(num_envs)
        self._kin_data = data
        log.info("mujoco_warp on %s: %d snakes; its kernels load from Warp's cache (%s) or compile at the first step "
                 "(about a minute on 2 CPU cores)", self.device, num_envs, wp.config.kernel_cache_dir)
        with warnings.catch_warnings(), wp.ScopedDevice(self.device):
            # The posts' friction 0 never reaches a contact: a contact takes the larger of its two geoms'
            # friction, and every snake geom has one > 0.
            warnings.filterwarnings("ignore", message=r"geom \d+: friction\[0\]")
            self._m = mjw.put_model(model)
            self._d = mjw.put_data(model, data, nworld=num_envs, nconmax=nconmax, njmax=njmax)
            self._qpos0 = wp.array(self.initial_state[self.qpos_slice], dtype=float)
            self._acc = wp.zeros((num_envs, model.nsensordata), dtype=float)
            self._active = wp.ones(num_envs, dtype=int)
            self._bad = wp.zeros(num_envs, dtype=int)
            d = self._d
            self._saved = tuple(wp.empty_like(a) for a in (d.qpos, d.qvel, d.qacc_warmstart, d.time))
        self._models: list[mujoco.MjModel] = []
        self._ctrl: wp.array | None = None  # [K, N, nu], allocated for the first window's K
        self._graph = None  # the captured window (CUDA only), for self._ctrl's K
        self._warm = False  # CUDA: kernels load on the first (eager) window, before any capture

    def use_models(self, models: list[mujoco.MjModel]) -> None:
        """Step world i with the values of ``models[i]`` (as BatchPhysics.use_models): the PER_SNAKE_FIELDS get one
        row per world, filled from the models by :meth:`models_changed`."""
        self._models = list(models)
        with wp.ScopedDevice(self.device):
            for name in PER_SNAKE_FIELDS:
                shared = getattr(self._m, name)
                setattr(self._m, name, wp.empty((self.num_envs, *shared.shape[1:]), dtype=shared.dtype))
        self._graph = None  # a captured window holds the shared arrays
        self.models_changed()

    def models_changed(self) -> None:
        """Upload the models' per-snake values (after a draw changed them)."""
        for name in PER_SNAKE_FIELDS if self._models else ():
            getattr(self._m, name).assign(np.stack([getattr(m, name) for m in self._models]).astype(np.float32))

    # ------------------------------------------------------------------ state
    @property
    def qpos(self) -> np.ndarray:
        return self._d.qpos.numpy().astype(np.float64)

    @property
    def qvel(self) -> np.ndarray:
        return self._d.qvel.numpy().astype(np.float64)

    @property
    def state(self) -> np.ndarray:
        state = np.empty((self.num_envs, self.nstate))
        state[:, 0] = self._d.time.numpy()
        state[:, self.qpos_slice], state[:, self.qvel_slice] = self.qpos, self.qvel
        return state

    @state.setter
    def state(self, value: np.ndarray) -> None:
        value = np.asarray(value, dtype=np.float32)
        self._d.time.assign(value[:, 0])
        self._d.qpos.assign(value[:, self.qpos_slice])
        self._d.qvel.assign(value[:, self.qvel_slice])

    def reset(self, mask: np.ndarray) -> None:
        if not np.any(mask):
            return
        d = self._d
        wp.launch(_reset, dim=self.num_envs, device=self.device,
                  inputs=[wp.array(np.asarray(mask, dtype=np.int32), dtype=int, device=self.device), self._qpos0,
                          d.qpos, d.qvel, d.qacc_warmstart, d.time])

    # ------------------------------------------------------------------ stepping
    def _window(self) -> None:
        """K steps on the device, accumulating every sensor's window mean into ``self._acc``."""
        d, k = self._d, self._ctrl.shape[0]
        self._acc.zero_()
        for i in range(k):
            wp.copy(d.ctrl, self._ctrl[i])
            mjw.step(self._m, d)
            wp.launch(_accumulate, dim=self._acc.shape, inputs=[d.sensordata, 1.0 / k, self._acc])

    def step(self, torque: np.ndarray, active: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """As :meth:`BatchPhysics.step`: torques [N, K, n] -> window means of the touch sensors [N, 4(n+1)] and
        the centre-of-mass velocity [N, 3], the curvature at the window's end [N, n]; ``self.diverged`` and
        ``self.readings``.

        Every world steps; a snake left out of ``active`` gets its state back afterwards and reports zeros.
        """
        d, k = self._d, torque.shape[1]
        partial = active is not None and not np.all(active)
        with wp.ScopedDevice(self.device):
            if self._ctrl is None or self._ctrl.shape[0] != k:
                self._ctrl, self._graph = wp.zeros((k, self.num_envs, self.model.nu), dtype=float), None
            self._ctrl.assign(np.ascontiguousarray(torque.transpose(1, 0, 2), dtype=np.float32))
            if self.snake.n_obstacles:
                d.mocap_pos.assign(self.obstacles.astype(np.float32))
            self._active.assign(np.ones(self.num_envs, np.int32) if not partial else active.astype(np.int32))
            if partial:
                for saved, now in zip(self._saved, (d.qpos, d.qvel, d.qacc_warmstart, d.time)):
                    wp.copy(saved, now)
            self._run_window()
            wp.launch(_settle, dim=self.num_envs,
                      inputs=[self._active, self._qpos0, QVEL_LIMIT, *self._saved, self._acc, d.sensordata, d.overflow,
                              d.qpos, d.qvel, d.qacc_warmstart, d.time, self._bad])
            if (d.overflow.numpy() & POOL_OVERFLOW).any():
                raise RuntimeError("mujoco_warp's contact pool overflowed: raise env.physics.nconmax (contacts per "
                                   "snake) or env.physics.njmax (constraint rows per snake)")
            acc, last = self._acc.numpy(), d.sensordata.numpy()
            self.diverged = self._bad.numpy().astype(bool)
        touch = acc[:, self.snake.touch_slice].astype(np.float64)
        com_velocity = acc[:, self.snake.com_velocity_slice].astype(np.float64)
        curvature = last[:, self.snake.curvature_slice].astype(np.float64)
        self.readings = {name: acc[:, sl].astype(np.float64) for name, sl in self.snake.sensor_slices.items()}
        quiet = self.diverged | (~active if partial else False)
        for out in (touch, com_velocity, curvature, *self.readings.values()):
            out[quiet] = 0.0
        return touch, com_velocity, curvature

    def _run_window(self) -> None:
        if not (self.device.is_cuda and self._warm):
            self._window()
            self._warm = True
            return
        if self._graph is None:
            with wp.ScopedCapture(device=self.device) as capture:
                self._window()
            self._graph = capture.graph
        wp.capture_launch(self._graph)
