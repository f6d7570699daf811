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
from typing import NamedTuple

import mujoco
import numpy as np
import torch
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
POOL_CHECK_EVERY = 50  # env windows between reads of the contact pool's overflow flag (sticky): a read waits for
# the device, so the env's own windows do it only this often


class Window(NamedTuple):
    """What one env window brings back, as float64 (bool for ``diverged``) torch tensors on the physics' device:
    window means of the touch sensors [N, 4(n+1)] and the centre-of-mass velocity [N, 3], the curvature [N, n] and
    qpos at the window's end, the CPG's last output psi [N, n], the divergence flags [N] and each registered
    sensor's window means."""

    touch: torch.Tensor
    com_velocity: torch.Tensor
    curvature: torch.Tensor
    psi: torch.Tensor
    qpos: torch.Tensor
    diverged: torch.Tensor
    readings: dict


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


@wp.kernel
def _cpg_substep(u_e: wp.array2d(dtype=float), kf: wp.array(dtype=float), x: wp.array3d(dtype=float),
                 y: wp.array3d(dtype=float), a: float, b: float, tau_r: float, tau_a: float, w_head: float,
                 w_tail: float, dt: float, x_new: wp.array3d(dtype=float), y_new: wp.array3d(dtype=float)):
    """One Euler step of eq. (2) for oscillator i of world w (snakerl.cpg.matsuoka_window's operations), into the
    ``*_new`` buffers: every oscillator reads its neighbours' state from before the step."""
    w, i = wp.tid()
    n = x.shape[2]
    gain_r = (1.0 / (kf[w] * tau_r)) * dt
    gain_a = (1.0 / (kf[w] * tau_a)) * dt
    for j in range(2):  # the extensor (u_e) and the flexor (1 - u_e)
        u = u_e[w, i]
        if j == 1:
            u = 1.0 - u_e[w, i]
        inhibition = float(0.0)
        if i > 0:
            inhibition = inhibition + w_head * y[w, j, i - 1]
        if i < n - 1:
            inhibition = inhibition + w_tail * y[w, j, i + 1]
        z = wp.max(x[w, j, i], 0.0)
        z_other = wp.max(x[w, 1 - j, i], 0.0)
        x_new[w, j, i] = x[w, j, i] + gain_r * (u - x[w, j, i] - a * z_other - b * y[w, j, i] - inhibition)
        y_new[w, j, i] = y[w, j, i] + gain_a * (z - y[w, j, i])


@wp.kernel
def _pneumatics_substep(use_cpg: int, x_new: wp.array3d(dtype=float), y_new: wp.array3d(dtype=float),
                        command_in: wp.array2d(dtype=float), gain: float, alpha: wp.array(dtype=float),
                        noise_std: wp.array(dtype=float), saturation: float, max_torque: float,
                        seed: wp.array(dtype=int), substep: int, x: wp.array3d(dtype=float),
                        y: wp.array3d(dtype=float), pressure: wp.array3d(dtype=float), psi: wp.array2d(dtype=float),
                        ctrl: wp.array2d(dtype=float)):
    """Commit the CPG step, then chamber pressures and the torque of link i (snakerl.robot.pneumatics):
    the command gain * psi clipped to [-1, 1] (or the held direct command), a first-order lag to each chamber's
    target, Gaussian noise from Warp's generator, and the saturating tanh."""
    w, i = wp.tid()
    n = x.shape[2]
    command = command_in[w, i]
    if use_cpg != 0:
        for j in range(2):
            x[w, j, i] = x_new[w, j, i]
            y[w, j, i] = y_new[w, j, i]
        psi[w, i] = wp.max(x[w, 0, i], 0.0) - wp.max(x[w, 1, i], 0.0)
        command = gain * psi[w, i]
    command = wp.min(wp.max(command, -1.0), 1.0)
    bend = float(0.0)
    for j in range(2):  # the + chamber fills for a positive command, the - chamber for a negative one
        target = wp.max(command, 0.0)
        if j == 1:
            target = wp.max(-command, 0.0)
        pressure[w, j, i] = pressure[w, j, i] + alpha[w] * (target - pressure[w, j, i])
        rng = wp.rand_init(seed[0], ((substep * x.shape[0] + w) * 2 + j) * n + i)
        observed = wp.min(wp.max(pressure[w, j, i] + noise_std[w] * wp.randn(rng), 0.0), 1.0)
        sign = 1.0
        if j == 1:
            sign = -1.0
        bend = bend + sign * wp.tanh(saturation * observed) / wp.tanh(saturation)
    ctrl[w, i] = max_torque * bend


class DeviceActuation:
    """The CPG window and the pneumatics of N snakes on the Warp device, inside the physics window: each physics
    step's torques are computed where MuJoCo steps, so a control step uploads only the tonic inputs and K_f
    [N, n + 1] (or the chamber commands) and brings back the CPG's last output with the sensors.

    Written as Warp kernels (not torch) so that a GPU window stays one captured CUDA graph. The arithmetic is the
    host's in float32; the pressure noise comes from Warp's generator, seeded anew each window from the env's
    torch generator (so it is seeded, but not the host's stream)."""

    def __init__(self, cpg_cfg, pneumatics, dt: float, num_envs: int, n: int, use_cpg: bool):
        self.cpg_cfg, self.pneumatics, self.dt, self.use_cpg = cpg_cfg, pneumatics, dt, use_cpg
        self.num_envs = num_envs
        self.x, self.y = wp.zeros((num_envs, 2, n), dtype=float), wp.zeros((num_envs, 2, n), dtype=float)
        self.x_new, self.y_new = wp.zeros_like(self.x), wp.zeros_like(self.y)
        self.pressure = wp.zeros((num_envs, 2, n), dtype=float)
        self.psi = wp.zeros((num_envs, n), dtype=float)
        self.u_e, self.command = wp.zeros((num_envs, n), dtype=float), wp.zeros((num_envs, n), dtype=float)
        self.kf = wp.ones(num_envs, dtype=float)
        self.alpha, self.noise_std = wp.zeros(num_envs, dtype=float), wp.zeros(num_envs, dtype=float)
        self.seed = wp.zeros(1, dtype=int)

    def reset(self, mask: torch.Tensor, cpg_state: torch.Tensor) -> None:
        """Snakes in ``mask`` [N] (bool, on the device) start from CPG states ``cpg_state`` [N, 4, n] (the other
        rows are not read) and empty chambers; nothing goes to the host."""
        rows = mask.reshape(-1, 1, 1)
        for array, value in ((self.x, cpg_state[:, :2]), (self.y, cpg_state[:, 2:]), (self.pressure, None)):
            view = wp.to_torch(array)
            start = torch.zeros_like(view) if value is None else value.to(view)
            view.copy_(torch.where(rows, start, view))

    def load(self, u_e: torch.Tensor, kf: torch.Tensor, command: torch.Tensor | None, seed: int) -> None:
        """This window's inputs (tensors on the device), and the pneumatics' (possibly per-snake,
        snakerl.env.randomize) lag and noise, which the host holds and uploads."""
        n = self.num_envs
        wp.to_torch(self.u_e).copy_(u_e)
        wp.to_torch(self.kf).copy_(kf.reshape(n))
        if command is not None:
            wp.to_torch(self.command).copy_(command)
        self.alpha.assign(np.broadcast_to(np.asarray(self.pneumatics.alpha, np.float32).reshape(-1), n))
        self.noise_std.assign(np.broadcast_to(np.asarray(self.pneumatics.noise_std, np.float32).reshape(-1), n))
        self.seed.assign(np.array([seed], dtype=np.int32))

    def substep(self, k: int, ctrl: wp.array) -> None:
        c, p = self.cpg_cfg, self.pneumatics.cfg
        dims = self.psi.shape
        if self.use_cpg:
            wp.launch(_cpg_substep, dim=dims, inputs=[self.u_e, self.kf, self.x, self.y, c.a, c.b, c.tau_r, c.tau_a,
                                                      c.w_head, c.w_tail, self.dt, self.x_new, self.y_new])
        wp.launch(_pneumatics_substep, dim=dims,
                  inputs=[int(self.use_cpg), self.x_new, self.y_new, self.command, c.output_gain, self.alpha,
                          self.noise_std, p.saturation, p.max_torque, self.seed, k, self.x, self.y, self.pressure,
                          self.psi, ctrl])


class WarpBatchPhysics:
    """States and obstacle positions [N, n_obstacles, 3] of N snakes, as BatchPhysics, on mujoco_warp.

    Two faces. The env's (:meth:`step_actuated`, :meth:`place_obstacles`, :meth:`reset`, :meth:`device_qpos`)
    takes and gives torch tensors on the device, views of Warp's arrays where it can, and waits for the device
    only every ``POOL_CHECK_EVERY`` windows. The host's (:meth:`step` with host torques, ``state``, ``qpos``, the
    host array ``obstacles`` that :meth:`step` uploads) gives numpy, as BatchPhysics does: for the parity tests and
    the benches, which drive both engines alike.
    """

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
        self.actuation: DeviceActuation | None = None  # set by drive(): the torques are made on the device
        self._graphs: dict = {}  # the captured windows (CUDA only), by (driven, K)
        self._warm: set = set()  # CUDA: a window's kernels load on its first (eager) run, before any capture
        self._windows = 0  # env windows run (step_actuated), for the pool check's pace

    def use_models(self, models: list[mujoco.MjModel]) -> None:
        """Step world i with the values of ``models[i]`` (as BatchPhysics.use_models): the PER_SNAKE_FIELDS get one
        row per world, filled from the models by :meth:`models_changed`."""
        self._models = list(models)
        with wp.ScopedDevice(self.device):
            for name in PER_SNAKE_FIELDS:
                shared = getattr(self._m, name)
                setattr(self._m, name, wp.empty((self.num_envs, *shared.shape[1:]), dtype=shared.dtype))
        self._graphs = {}  # a captured window holds the shared arrays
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

    def reset(self, mask) -> None:
        """Restart the worlds in ``mask`` [N] (numpy, or a bool tensor on the device) from the initial state."""
        if isinstance(mask, np.ndarray):
            if not mask.any():
                return
            flags = wp.array(mask.astype(np.int32), dtype=int, device=self.device)
        else:
            flags = wp.from_torch(mask.to(torch.int32).contiguous())
        d = self._d
        wp.launch(_reset, dim=self.num_envs, device=self.device,
                  inputs=[flags, self._qpos0, d.qpos, d.qvel, d.qacc_warmstart, d.time])

    def device_qpos(self) -> torch.Tensor:
        return wp.to_torch(self._d.qpos).to(torch.float64)

    def place_obstacles(self, mask: torch.Tensor, field: torch.Tensor) -> None:
        """Posts at ``field`` [N, n_obstacles, 2] (on the ground) for the worlds in ``mask`` [N], on the device."""
        posts = wp.to_torch(self._d.mocap_pos)
        field = torch.cat((field, torch.zeros_like(field[..., :1])), dim=-1).to(posts)
        posts.copy_(torch.where(mask.reshape(-1, 1, 1), field, posts))

    def body_positions(self, index: int) -> np.ndarray:
        """Host kinematics of snake ``index`` from the device's state and posts (for recordings)."""
        self.obstacles = self._d.mocap_pos.numpy().astype(np.float64)
        return BatchPhysics.body_positions(self, index)

    # ------------------------------------------------------------------ stepping
    def drive(self, actuation: DeviceActuation) -> None:
        """Make each window's torques on the device with ``actuation`` (:meth:`step_actuated`)."""
        self.actuation = actuation

    def _window(self, k: int, driven: bool) -> None:
        """K steps on the device, accumulating every sensor's window mean into ``self._acc``."""
        d = self._d
        self._acc.zero_()
        for i in range(k):
            if driven:
                self.actuation.substep(i, d.ctrl)
            else:
                wp.copy(d.ctrl, self._ctrl[i])
            mjw.step(self._m, d)
            wp.launch(_accumulate, dim=self._acc.shape, inputs=[d.sensordata, 1.0 / k, self._acc])

    def step(self, torque: np.ndarray, active: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """As :meth:`BatchPhysics.step`: torques [N, K, n] -> window means of the touch sensors [N, 4(n+1)] and
        the centre-of-mass velocity [N, 3], the curvature at the window's end [N, n]; ``self.diverged`` and
        ``self.readings``. The host's face: the posts come from ``self.obstacles``.

        Every world steps; a snake left out of ``active`` gets its state back afterwards and reports zeros.
        """
        k = torque.shape[1]
        with wp.ScopedDevice(self.device):
            if self._ctrl is None or self._ctrl.shape[0] != k:
                self._ctrl = wp.zeros((k, self.num_envs, self.model.nu), dtype=float)
                self._graphs.pop((False, k), None)
            self._ctrl.assign(np.ascontiguousarray(torque.transpose(1, 0, 2), dtype=np.float32))
            if self.snake.n_obstacles:
                self._d.mocap_pos.assign(self.obstacles.astype(np.float32))
        touch, com_velocity, curvature, diverged, readings = self._step(k, False, active)
        self._check_pool()
        self.diverged = diverged.cpu().numpy()
        self.readings = {name: r.cpu().numpy() for name, r in readings.items()}
        return touch.cpu().numpy(), com_velocity.cpu().numpy(), curvature.cpu().numpy()

    def step_actuated(self, steps: int, u_e: torch.Tensor, kf: torch.Tensor, command: torch.Tensor | None,
                      seed: int, active: np.ndarray | None = None) -> Window:
        """The env's window: ``steps`` physics steps whose torques are made on the device from the tonic inputs u_e
        [N, n] and K_f [N, 1] (or the chamber commands [N, n], held), tensors on the device."""
        with wp.ScopedDevice(self.device):
            self.actuation.load(u_e, kf, command, seed)
        touch, com_velocity, curvature, diverged, readings = self._step(steps, True, active)
        self._windows += 1
        if self._windows % POOL_CHECK_EVERY == 0:
            self._check_pool()
        psi = wp.to_torch(self.actuation.psi).to(torch.float64)
        return Window(touch, com_velocity, curvature, psi, self.device_qpos(), diverged, readings)

    def _check_pool(self) -> None:
        if (self._d.overflow.numpy() & POOL_OVERFLOW).any():
            raise RuntimeError("mujoco_warp's contact pool overflowed: raise env.physics.nconmax (contacts per "
                               "snake) or env.physics.njmax (constraint rows per snake)")

    def _step(self, k: int, driven: bool, active: np.ndarray | None) -> tuple:
        d = self._d
        partial = active is not None and not np.all(active)
        with wp.ScopedDevice(self.device):
            self._active.assign(np.ones(self.num_envs, np.int32) if not partial else active.astype(np.int32))
            if partial:
                for saved, now in zip(self._saved, (d.qpos, d.qvel, d.qacc_warmstart, d.time)):
                    wp.copy(saved, now)
            self._run_window(k, driven)
            wp.launch(_settle, dim=self.num_envs,
                      inputs=[self._active, self._qpos0, QVEL_LIMIT, *self._saved, self._acc, d.sensordata, d.overflow,
                              d.qpos, d.qvel, d.qacc_warmstart, d.time, self._bad])
        acc, last = wp.to_torch(self._acc), wp.to_torch(d.sensordata)
        diverged = wp.to_torch(self._bad) != 0
        quiet = diverged | ~wp.to_torch(self._active).bool() if partial else diverged
        quiet = quiet.reshape(-1, 1)

        def reading(source, sl):  # float64 copies: the next window overwrites the device's arrays
            return torch.where(quiet, 0.0, source[:, sl].to(torch.float64))

        snake = self.snake
        readings = {name: reading(acc, sl) for name, sl in snake.sensor_slices.items()}
        return (reading(acc, snake.touch_slice), reading(acc, snake.com_velocity_slice),
                reading(last, snake.curvature_slice), diverged, readings)

    def _run_window(self, k: int, driven: bool) -> None:
        if not (self.device.is_cuda and (driven, k) in self._warm):
            self._window(k, driven)
            self._warm.add((driven, k))
            return
        if (driven, k) not in self._graphs:
            with wp.ScopedCapture(device=self.device) as capture:
                self._window(k, driven)
            self._graphs[driven, k] = capture.graph
        wp.capture_launch(self._graphs[driven, k])
