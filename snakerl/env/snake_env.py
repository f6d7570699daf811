"""SnakeEnv: a TorchRL EnvBase holding N soft snakes in one batch.

One step: the action (tonic inputs u^e for the n links and K_f, or n chamber commands when
``actuation: direct``) is held for ``control_dt``. The CPG output and the chamber torques for the whole
window are computed first for all snakes in numpy; then MuJoCo steps all snakes on a thread pool; then the
sensors, the task rules and the APF reward are evaluated in numpy and written to the TensorDict. On the warp
backend everything stays on the Warp device: the CPG and the pneumatics run inside the physics window
(``DeviceActuation``), and the same rules run on torch tensors there (snakerl.env.arrays), so the env's state, its
outputs and its device are the physics' (no copy to the host per step; a reset brings its mask to the host only
for the world draws of ``env.randomize``). There ``cpg_state`` and ``pressure`` are not used.

Observations (Section III-B's zeta, by name), for n links:

====================  =========  ==============================================================================
key                   width      value
====================  =========  ==============================================================================
``goal``              4          rho_g, d(rho_g)/dt, theta_g, d(theta_g)/dt (zeta_1:4)
``curvature``         n          kappa_1..n (zeta_5:8)
``contact``           2(n + 1)   the contact vector f squashed, tanh(f / contact_scale) (zeta_15:24)
``nearest_obstacle``  2          distance to the nearest obstacle surface (clipped to obstacle_sensing_range) and
                                 its head-frame bearing (zeta_25:26)
``is_init``           1 (bool)   True at a reset and on the step after a snake diverged and the env reset it
``<sensor>``          its own    each of ``env.sensors``, a registered sensor's window means (snakerl.robot.sensors)
====================  =========  ==============================================================================

zeta_9:14 (C1's previous outputs: its raw tonic actions a1, its option, its beta) are not the env's: they are
C1's own memory, ``c1_prev_action`` / ``c1_prev_option`` / ``c1_prev_beta``, which C1 writes under ``("next",
...)`` and whose reset values a :class:`~torchrl.envs.TensorDictPrimer` sets (see snakerl.controllers.c1). Each
policy declares the keys it reads and concatenates them in a fixed order, so a new sensor is a new key that
no trained policy reads. ``contact_force`` (raw f) and the rest are diagnostics no policy reads.

Positions (goal distance, obstacle distances) are the head's; the velocity v of the APF reward, the jam
detector and the missing rule (output ``velocity``) is the whole snake's centre-of-mass velocity averaged over
the control window (``head_velocity`` is the head's own): the head itself swings sideways with every wave, which would make "velocity toward
the goal negative for 60 steps" almost never hold.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from snakerl.config import EnvConfig
from snakerl.cpg import MatsuokaCPG
from snakerl.env import reward as apf
from snakerl.env.arrays import TorchDraws, namespace, rows_of
from snakerl.env.randomize import World
from snakerl.env.task import (FAILURE_NONE, TaskState, gait_window_steps, obstacle_field, sample_goals, update_rules,
                              wrap_angle)
from snakerl.robot.batch import BatchPhysics
from snakerl.robot.builder import build_snake, contact_vector
from snakerl.robot.pneumatics import Pneumatics
from snakerl.robot.sensors import sensor_layout

DTYPE = torch.float32
FLAG_KEYS = ("event", "jammed", "goal_reached", "diverged", "head_contact", "is_init")
VECTOR_KEYS = ("goal", "curvature", "contact", "nearest_obstacle", "contact_force", "cpg_output", "head_position",
               "head_velocity", "velocity", "goal_velocity", "goal_position", "tonic_input", "kf", "r_goal", "r_att",
               "r_rep")


ACTION_CHECK_EVERY = 50  # device steps between reads of the non-finite-action flag
OBSERVATION_KEYS = ("goal", "curvature", "contact", "nearest_obstacle")  # the float observations a policy reads


def observation_layout(n_links: int) -> dict[str, list[float]]:
    """Each float observation's typical magnitude, one value per entry (so its length is the entry's width):
    policies divide their inputs by it so that they are O(1)."""
    n = n_links
    return {"goal": [1.5, 0.2, np.pi, 2.0], "curvature": [10.0] * n, "contact": [1.0] * (2 * (n + 1)),
            "nearest_obstacle": [0.5, np.pi]}


def readable_layout(cfg: EnvConfig) -> dict[str, list[float]]:
    """Every float entry a policy may read, each with its typical magnitude: the observations above, the CPG's
    output psi at the window's end (the wave the chambers were driven with: beside the curvature it caused, it shows
    the pneumatic lag) and the scenario's sensors."""
    n = cfg.robot.n_links
    return observation_layout(n) | {"cpg_output": [0.1] * n} | sensor_layout(cfg)


def heading_of(qpos, bend=None):
    """The snake's locomotion direction: the mean yaw of its n+1 rigid bodies.

    The head's yaw comes from its free-joint quaternion (w, x, y, z); body i is turned from the head by the
    bending of links 1..i (the hinges turn about z only), ``bend`` [N, n] in rad. Averaging over the bodies
    cancels most of the wave, where the head alone swings by tens of degrees every cycle.
    """
    xp = namespace(qpos)
    w, x, y, z = qpos[:, 3], qpos[:, 4], qpos[:, 5], qpos[:, 6]
    head = xp.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    if bend is None:
        return head
    return head + xp.sum(xp.cumulative_sum(bend, axis=1), axis=1) / (bend.shape[1] + 1)


class SnakeEnv(EnvBase):
    """A batch of ``num_envs`` soft snakes in the scenario that ``cfg`` describes."""

    batch_locked = True

    def __init__(self, cfg: EnvConfig, num_envs: int = 1, seed: int = 0):
        on_device = cfg.physics.backend == "warp"
        super().__init__(batch_size=torch.Size([num_envs]), device=cfg.physics.device if on_device else "cpu")
        self.cfg = cfg
        self.n = cfg.robot.n_links
        self.num_envs = num_envs
        self.snake = build_snake(cfg)
        self.on_device = on_device  # the rules run in torch on the physics' device (else numpy on the host)
        self.cpg = MatsuokaCPG(cfg.cpg, self.n)
        self.pneumatics = Pneumatics(cfg.robot.pneumatics, cfg.physics_dt)
        self.actuation = None  # warp: the CPG and the pneumatics run on the device, inside the physics window
        if on_device:
            from array_api_compat import torch as xp

            from snakerl.robot.warp_batch import DeviceActuation, WarpBatchPhysics  # imports Warp where it is used

            p = cfg.physics
            self.physics = WarpBatchPhysics(self.snake, num_envs, p.device, p.nconmax, p.njmax)
            self.actuation = DeviceActuation(cfg.cpg, self.pneumatics, cfg.physics_dt, num_envs, self.n,
                                             use_cpg=cfg.actuation == "cpg")
            self.physics.drive(self.actuation)
        else:
            xp = np
            self.physics = BatchPhysics(self.snake, num_envs, cfg.num_threads)
        self.xp = xp
        self.world = World(cfg, self.snake, self.physics, self.pneumatics, num_envs)  # env.randomize
        self.radii = self._array(cfg.goal.accept_radii)
        self.reward_terms = {name: (apf.REWARD_TERMS[name], weight) for name, weight in cfg.reward.terms.items()}
        self._divergences = 0
        self._divergences_device = None  # on the device: a running count there, read when asked for
        self._bad_action, self._steps_unchecked = None, 0  # on the device: see _check_action
        self._make_specs()
        self._set_seed(seed)
        self._allocate()

    def _array(self, value):
        """``value`` as a float64 array where the rules run (numpy, or a tensor on the device)."""
        return self.xp.asarray(value, dtype=self.xp.float64, device=self.device if self.on_device else None)

    def _full(self, shape, value, dtype=None):
        return self.xp.full(shape, value, dtype=dtype or self.xp.float64,
                            device=self.device if self.on_device else None)

    def _take(self, a, mask):
        """The rows a masked update computes from: the masked ones on the host (its random streams draw for those
        alone), every row on the device (no wait for the mask's count)."""
        return a[mask] if not self.on_device else a

    def _put(self, a, mask, value):
        """``a`` with its rows in ``mask`` replaced by ``value`` (computed from :meth:`_take`'s rows)."""
        if not self.on_device:
            a[mask] = value
            return a
        return self.xp.where(rows_of(mask, a), value, a)

    @property
    def divergence_count(self) -> int:
        """Snakes that diverged (and were reset) since the env was made; on the device a read waits for it."""
        extra = 0 if self._divergences_device is None else int(self._divergences_device)
        return self._divergences + extra

    @divergence_count.setter
    def divergence_count(self, value: int) -> None:
        self._divergences, self._divergences_device = int(value), None

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        n, b = self.n, self.batch_size
        c = self.cfg.cpg
        if self.cfg.actuation == "cpg":
            low = torch.cat((torch.zeros(n), torch.tensor([c.kf_min]))).expand(*b, n + 1)
            high = torch.cat((torch.ones(n), torch.tensor([c.kf_max]))).expand(*b, n + 1)
            self.action_spec = Bounded(low=low.clone(), high=high.clone(), shape=(*b, n + 1), dtype=DTYPE)
        else:
            self.action_spec = Bounded(low=-1.0, high=1.0, shape=(*b, n), dtype=DTYPE)
        sizes = {key: len(scale) for key, scale in observation_layout(n).items()}
        sizes.update({"contact_force": 2 * (n + 1), "cpg_output": n, "head_position": 2, "head_velocity": 2,
                      "velocity": 2, "goal_velocity": 1, "goal_position": 2, "tonic_input": n, "kf": 1, "r_goal": 1,
                      "r_att": 1, "r_rep": 1})
        sizes.update({name: len(scale) for name, scale in sensor_layout(self.cfg).items()})
        spec = {k: Unbounded(shape=(*b, sizes[k]), dtype=DTYPE) for k in (*VECTOR_KEYS, *self.snake.sensor_slices)}
        spec.update({f"r_{name}": Unbounded(shape=(*b, 1), dtype=DTYPE) for name in self.reward_terms})
        spec.update({k: Binary(n=1, shape=(*b, 1), dtype=torch.bool) for k in FLAG_KEYS})
        spec["failure"] = Categorical(3, shape=(*b, 1), dtype=torch.int64)
        spec.update(self.world.specs(b))
        self.observation_spec = Composite(spec, shape=b)
        self.reward_spec = Unbounded(shape=(*b, 1), dtype=DTYPE)
        self.done_spec = Composite(
            done=Binary(n=1, shape=(*b, 1), dtype=torch.bool),
            terminated=Binary(n=1, shape=(*b, 1), dtype=torch.bool),
            truncated=Binary(n=1, shape=(*b, 1), dtype=torch.bool),
            shape=b,
        )

    def _set_seed(self, seed: int | None) -> None:
        seed = 0 if seed is None else int(seed)
        self.rng = np.random.default_rng(seed)
        self.torch_rng = torch.Generator().manual_seed(seed)
        self.draws = TorchDraws(seed, self.device) if self.on_device else self.rng  # goals and obstacle fields
        self.world.seed(seed, self.device if self.on_device else None)

    def _allocate(self) -> None:
        n, N = self.n, self.num_envs
        device = self.device if self.on_device else None
        self.task = TaskState.zeros(N, self.cfg.goal.level, gait_window_steps(self.cfg), self.xp, device)
        start = self.cpg.initial_state(N, self.torch_rng)  # drawn on both paths: the streams after it are alike
        if not self.on_device:
            self._cpg = start.numpy()
            self.cpg_state = torch.from_numpy(self._cpg)  # a view: the step updates self._cpg in place
            self._pressure = np.zeros((N, 2, n))
            self.pressure = torch.from_numpy(self._pressure)
        self.position = self._full((N, 2), 0.0)
        self.heading = self._full((N,), 0.0)
        self.rho = self._full((N,), 0.0)
        self.theta = self._full((N,), 0.0)
        self.obstacles = self._full((N, self.snake.n_obstacles, 2), 0.0)
        self.held = np.zeros(N, dtype=bool)

    def hold(self, mask: np.ndarray | None) -> None:
        """Stop stepping the physics of the snakes in ``mask`` [N] (None: none), e.g. evaluation tests that ended.

        A held snake's bodies stay where they are and it senses no contact or motion; its CPG, pneumatics and
        task rules still run, so every random draw and every other snake's outputs are exactly those of a run
        without holding. What it reports while held means nothing: read only the snakes not held.
        """
        self.held[:] = False if mask is None else np.asarray(mask, dtype=bool).reshape(self.num_envs)

    # ------------------------------------------------------------------ curriculum
    def set_level(self, level: int) -> None:
        """Curriculum: the accepting radius index used from the next task on."""
        if not 0 <= level < len(self.radii):
            raise ValueError(f"level={level} is invalid: allowed 0..{len(self.radii) - 1}")
        self.task.level[:] = level

    # ------------------------------------------------------------------ task plumbing
    def _new_tasks(self, mask) -> None:
        """Sample a goal and an obstacle field for the snakes in ``mask`` from their current pose."""
        if not self.on_device and not mask.any():
            return
        position = self._take(self.position, mask)
        goals = sample_goals(self.cfg, position, self._take(self.heading, mask), self.draws)
        self.task.goal = self._put(self.task.goal, mask, goals)
        self.task.new_task(mask)
        if self.snake.n_obstacles:
            field = obstacle_field(self.cfg, position, goals, self.draws)
            self.obstacles = self._put(self.obstacles, mask, field)
            if self.on_device:
                self.physics.place_obstacles(mask, field)
            else:
                self.physics.obstacles[mask, :, :2] = field
                self.physics.obstacles[mask, :, 2] = 0.0
        rho, theta = self._goal_geometry()
        self.rho = self._put(self.rho, mask, self._take(rho, mask))
        self.theta = self._put(self.theta, mask, self._take(theta, mask))

    def _goal_geometry(self):
        xp = self.xp
        to_goal = self.task.goal - self.position
        rho = xp.linalg.vector_norm(to_goal, axis=1)
        theta = wrap_angle(xp.atan2(to_goal[:, 1], to_goal[:, 0]) - self.heading)
        return rho, theta

    def _nearest_obstacle(self):
        xp = self.xp
        if self.snake.n_obstacles == 0:
            return self._full((self.num_envs,), math.inf), self._full((self.num_envs,), 0.0)
        diff = self.obstacles - self.position[:, None, :]
        dist = xp.linalg.vector_norm(diff, axis=-1) - self.cfg.obstacles.radius
        j = xp.argmin(dist, axis=1)[:, None]
        nearest = xp.take_along_axis(diff, j[..., None], axis=1)[:, 0]
        angle = wrap_angle(xp.atan2(nearest[:, 1], nearest[:, 0]) - self.heading)
        return xp.maximum(xp.take_along_axis(dist, j, axis=1)[:, 0], 0.0), angle

    def _reset_snakes(self, mask, diverged: bool = False) -> None:
        """A new episode for the snakes in ``mask``. On the device, snakes that ``diverged`` (the physics restarted
        them there) keep their drawn world until their episode's reset (the draws are the host's) and start their
        CPG from the device's own generator (the host's draws for the explicit resets alone)."""
        if not self.on_device:
            self.world.draw(mask)
            self.physics.reset(mask)
            count = int(mask.sum())
            self.cpg_state[torch.from_numpy(mask)] = self.cpg.initial_state(count, self.torch_rng)
            self.pressure[torch.from_numpy(mask)] = 0.0
            qpos = self.physics.qpos
        else:
            self.physics.reset(mask)
            generator = self.draws.generator if diverged else self.torch_rng
            start = self.cpg.initial_state(self.num_envs, generator).to(self.device)
            self.actuation.reset(mask, start)
            qpos = self.physics.device_qpos()
        self.position = self._put(self.position, mask, self._take(qpos[:, :2], mask))
        self.heading = self._put(self.heading, mask, heading_of(self._take(qpos, mask)))  # straight after a reset
        self.task.steps = self._put(self.task.steps, mask, 0)
        self._new_tasks(mask)

    # ------------------------------------------------------------------ EnvBase API
    def _reset(self, tensordict: TensorDictBase | None, **kwargs) -> TensorDictBase:
        xp, N = self.xp, self.num_envs
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(N)
            mask = mask.to(self.device) if self.on_device else mask.cpu().numpy().astype(bool)
        else:
            mask = self._full((N,), True, xp.bool)
        if self.on_device and self.world.enabled:
            self.world.draw(mask.cpu().numpy())  # the draws are the host's: one wait per reset
        self._reset_snakes(mask)
        zeros, no = self._full((N,), 0.0), self._full((N,), False, xp.bool)
        out = self._observe(self._full((N, 4 * (self.n + 1)), 0.0), self._full((N, self.n), 0.0),
                            self._full((N, self.n), 0.0), zeros, zeros, self._full((N, 2), 0.0),
                            {name: self._array(r) for name, r in self.physics.zero_readings(N).items()})
        out["velocity"], out["goal_velocity"], out["head_contact"] = self._full((N, 2), 0.0), zeros, no
        out.update(self._flags(no, no, self._full((N,), 0, xp.int64), no))
        out["is_init"] = mask
        out.update({"r_goal": zeros, "r_att": zeros, "r_rep": zeros,
                    **{f"r_{name}": zeros for name in self.reward_terms},
                    "tonic_input": self._full((N, self.n), 0.5), "kf": self._full((N, 1), self.cfg.cpg.kf_max)})
        done = torch.zeros(N, 1, dtype=torch.bool, device=self.device)
        return self._to_tensordict(out, done=done, terminated=done.clone(), truncated=done.clone())

    def _inputs(self, action: torch.Tensor):
        """The action as (u_e [N, n], K_f [N, 1], the chamber commands [N, n] or None), clipped to their ranges."""
        xp = self.xp
        act = action.detach().to(torch.float64)
        act = act if self.on_device else act.numpy()
        if self.cfg.actuation == "cpg":  # minimum/maximum: np.clip's Python wrapper costs more than the maths
            u_e = xp.minimum(xp.maximum(act[:, : self.n], 0.0), 1.0)
            kf = xp.minimum(xp.maximum(act[:, self.n:], self.cfg.cpg.kf_min), self.cfg.cpg.kf_max)
            return u_e, kf, None
        return self._full((self.num_envs, self.n), 0.5), self._full((self.num_envs, 1), math.nan), \
            xp.minimum(xp.maximum(act, -1.0), 1.0)

    def _window_torques(self, u_e: np.ndarray, kf: np.ndarray, command: np.ndarray | None
                        ) -> tuple[np.ndarray, np.ndarray]:
        """Chamber torques [N, K, n] for the control window and the CPG's last output psi [N, n], float64 numpy.

        The CPG and the pneumatics run in numpy on the env's own state arrays (``cpg_state`` and ``pressure``
        are torch views of them), which is a fraction of torch's per-operation cost at these sizes.
        """
        k = self.cfg.substeps
        if command is None:
            state, psi = self.cpg.rollout_numpy(self._cpg, u_e, kf, k, self.cfg.physics_dt)
            self._cpg[...] = state
            commands = self.cfg.cpg.output_gain * psi
            psi_end = psi[:, -1]
        else:
            commands = np.broadcast_to(command[:, None, :], (self.num_envs, k, self.n))
            psi_end = np.zeros((self.num_envs, self.n))
        pressure, torque = self.pneumatics.rollout_numpy(self._pressure, commands, self.torch_rng)
        self._pressure[...] = pressure
        return torque, psi_end

    def _physics_window(self, action: torch.Tensor):
        """One control window: the clipped inputs and what the physics brings back, where the rules run."""
        u_e, kf, command = self._inputs(action)
        active = ~self.held if self.held.any() else None
        if self.on_device:  # the window's torques are made on the device
            self._check_action(action)
            seed = int(torch.randint(2**31 - 1, (), generator=self.torch_rng))
            self.world.push(self.heading, ~self.held)
            w = self.physics.step_actuated(self.cfg.substeps, u_e, kf, command, seed, active)
            return u_e, kf, w.touch, w.com_velocity, w.curvature, w.psi, w.qpos, w.diverged, w.readings
        if not np.isfinite(action.detach().numpy()).all():  # numpy's check costs a tenth of torch's here
            raise ValueError("action contains NaN or inf: every entry must be finite")
        torque, psi_end = self._window_torques(u_e, kf, command)
        self.world.push(self.heading, ~self.held)
        touch, com_velocity, curvature_rad = self.physics.step(torque, active)
        p = self.physics
        return u_e, kf, touch, com_velocity, curvature_rad, psi_end, p.qpos, p.diverged, p.readings

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        xp = self.xp
        (u_e, kf, touch, com_velocity, curvature_rad, psi_end, qpos, diverged,
         readings) = self._physics_window(tensordict.get("action"))
        dt = self.cfg.control_dt

        velocity = com_velocity[:, :2]
        head_velocity = xp.where(diverged[:, None], 0.0, (qpos[:, :2] - self.position) / dt)
        self.position[:], self.heading[:] = qpos[:, :2], heading_of(qpos, curvature_rad)
        rho, theta = self._goal_geometry()
        rho_dot, theta_dot = (rho - self.rho) / dt, wrap_angle(theta - self.theta) / dt
        self.rho[:], self.theta[:] = rho, theta

        level = self.task.level
        reached = rho < self.radii[level]
        total, r_goal, r_att, r_rep = apf.apf_reward(self.cfg.reward, self.position, velocity, self.task.goal,
                                                     self.obstacles, self.cfg.obstacles.radius, rho, theta,
                                                     self.radii, level, reached)
        extra = {}
        if self.reward_terms:
            inputs = apf.RewardInputs(self.position, velocity, self.task.goal, self.obstacles, rho, theta, reached, u_e,
                                      touch)
            for name, (term, weight) in self.reward_terms.items():
                extra[f"r_{name}"] = term(inputs)
                total = total + weight * extra[f"r_{name}"]
        to_goal = (self.task.goal - self.position) / xp.maximum(rho, 1e-9)[:, None]
        head_contact = xp.sum(touch[:, :4], axis=1) > 0
        goal_velocity = xp.sum(velocity * to_goal, axis=1)
        jammed, failure = update_rules(self.cfg, self.task, head_contact, goal_velocity, reached)
        self.task.steps += 1
        truncated = self.task.steps >= self.cfg.episode_steps

        if self.on_device or diverged.any():  # the device does it for every snake, without asking which
            self._count_divergences(diverged)
            self._reset_snakes(diverged, diverged=True)
            rho_dot = xp.where(diverged, 0.0, rho_dot)
            theta_dot = xp.where(diverged, 0.0, theta_dot)
            total = xp.where(diverged, 0.0, total)
        ended = reached | (failure != FAILURE_NONE) if self.cfg.failures_end_tasks else reached
        self._new_tasks(ended & ~diverged)

        out = self._observe(touch, curvature_rad, psi_end, rho_dot, theta_dot, head_velocity, readings)
        out["velocity"], out["goal_velocity"], out["head_contact"] = velocity, goal_velocity, head_contact
        out.update(self._flags(jammed, reached, failure, diverged))
        out["is_init"] = diverged
        out.update({"r_goal": r_goal, "r_att": r_att, "r_rep": r_rep, **extra, "tonic_input": u_e, "kf": kf})
        out["reward"] = total
        done = torch.as_tensor(truncated, device=self.device).unsqueeze(-1)
        return self._to_tensordict(out, done=done, terminated=torch.zeros_like(done), truncated=done.clone())

    def _check_action(self, action: torch.Tensor) -> None:
        """On the device: the non-finite check of every action, read every ``ACTION_CHECK_EVERY`` steps (a read
        waits for the device); a non-finite action meanwhile diverges its snake, which restarts alone."""
        bad = ~torch.isfinite(action).all()
        self._bad_action = bad if self._bad_action is None else self._bad_action | bad
        self._steps_unchecked += 1
        if self._steps_unchecked >= ACTION_CHECK_EVERY:
            flagged, self._bad_action, self._steps_unchecked = bool(self._bad_action), None, 0
            if flagged:
                raise ValueError(f"action contained NaN or inf in the last {ACTION_CHECK_EVERY} steps: every entry "
                                 "must be finite")

    def _count_divergences(self, diverged) -> None:
        if not self.on_device:
            self._divergences += int(diverged.sum())
            return
        count = diverged.sum()
        self._divergences_device = count if self._divergences_device is None else self._divergences_device + count

    # ------------------------------------------------------------------ outputs
    def _observe(self, touch, curvature_rad, psi, rho_dot, theta_dot, velocity, readings) -> dict:
        xp = self.xp
        kappa = curvature_rad / self.cfg.robot.link_length
        f = contact_vector(self.world.sense(touch))
        d_o, angle_o = self._nearest_obstacle()
        event = (xp.linalg.vector_norm(f, axis=1) > 0) | (d_o < self.cfg.event.detection_distance)
        goal = xp.stack((self.rho, rho_dot, self.theta, theta_dot), axis=1)
        nearest = xp.stack((xp.minimum(d_o, self.cfg.obstacle_sensing_range), angle_o), axis=1)
        return {"goal": goal, "curvature": kappa, "contact": xp.tanh(f / self.cfg.contact_scale),
                "nearest_obstacle": nearest, "contact_force": f, "cpg_output": psi,
                "head_position": xp.asarray(self.position, copy=True), "head_velocity": velocity,
                "goal_position": xp.asarray(self.task.goal, copy=True), "event": event, **readings,
                **self.world.observed()}

    @staticmethod
    def _flags(jammed, reached, failure, diverged) -> dict:
        return {"jammed": jammed, "goal_reached": reached, "failure": failure, "diverged": diverged}

    def _to_tensordict(self, out: dict, **done) -> TensorDictBase:
        """One fresh tensor per key (float32, bool, or int64 for ``failure``), [N, width], on the env's device."""
        data = {}
        for key, value in out.items():
            if not self.on_device:
                value = np.asarray(value)
                value = torch.from_numpy(np.array(value) if value.dtype == np.bool_ else value.astype(
                    np.int64 if key == "failure" else np.float32))
            elif value.dtype != torch.bool:
                value = value.to(torch.int64 if key == "failure" else torch.float32)
            data[key] = value[:, None] if value.ndim == 1 else value
        data.update(done)
        return TensorDict(data, batch_size=self.batch_size, device=self.device if self.on_device else None)
