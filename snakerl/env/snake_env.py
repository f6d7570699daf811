"""SnakeEnv: a TorchRL EnvBase holding N soft snakes in one batch.

One step: the action (tonic inputs u^e for the n links and K_f, or n chamber commands when
``actuation: direct``) is held for ``control_dt``. The CPG output and the chamber torques for the whole
window are computed first for all snakes in torch; then MuJoCo steps all snakes on a thread pool; then the
sensors, the task rules and the APF reward are evaluated in numpy and written to the TensorDict. On the warp
backend the CPG and the pneumatics run on the Warp device inside the physics window instead (``DeviceActuation``);
there ``cpg_state`` and ``pressure`` only hold the reset values the device starts from.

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

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from snakerl.config import EnvConfig
from snakerl.cpg import MatsuokaCPG
from snakerl.env import reward as apf
from snakerl.env.arrays import namespace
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
        super().__init__(batch_size=torch.Size([num_envs]), device="cpu")
        self.cfg = cfg
        self.n = cfg.robot.n_links
        self.num_envs = num_envs
        self.snake = build_snake(cfg)
        if cfg.physics.backend == "warp":
            from snakerl.robot.warp_batch import WarpBatchPhysics  # imports Warp: only where it is used

            p = cfg.physics
            self.physics = WarpBatchPhysics(self.snake, num_envs, p.device, p.nconmax, p.njmax)
        else:
            self.physics = BatchPhysics(self.snake, num_envs, cfg.num_threads)
        self.cpg = MatsuokaCPG(cfg.cpg, self.n)
        self.pneumatics = Pneumatics(cfg.robot.pneumatics, cfg.physics_dt)
        self.actuation = None  # warp: the CPG and the pneumatics run on the device, inside the physics window
        if cfg.physics.backend == "warp":
            from snakerl.robot.warp_batch import DeviceActuation

            self.actuation = DeviceActuation(cfg.cpg, self.pneumatics, cfg.physics_dt, num_envs, self.n,
                                             use_cpg=cfg.actuation == "cpg")
            self.physics.drive(self.actuation)
        self.world = World(cfg, self.snake, self.physics, self.pneumatics, num_envs)  # env.randomize
        self.radii = np.asarray(cfg.goal.accept_radii, dtype=np.float64)
        self.reward_terms = {name: (apf.REWARD_TERMS[name], weight) for name, weight in cfg.reward.terms.items()}
        self.divergence_count = 0
        self._make_specs()
        self._set_seed(seed)
        self._allocate()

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
        self.world.seed(seed)

    def _allocate(self) -> None:
        n, N = self.n, self.num_envs
        self.task = TaskState.zeros(N, self.cfg.goal.level, gait_window_steps(self.cfg))
        self._cpg = self.cpg.initial_state(N, self.torch_rng).numpy()
        self.cpg_state = torch.from_numpy(self._cpg)  # a view: the step updates self._cpg in place
        self._pressure = np.zeros((N, 2, n))
        self.pressure = torch.from_numpy(self._pressure)
        self.position = np.zeros((N, 2))
        self.heading = np.zeros(N)
        self.rho = np.zeros(N)
        self.theta = np.zeros(N)
        self.obstacles = np.zeros((N, self.snake.n_obstacles, 2))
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
    def _new_tasks(self, mask: np.ndarray) -> None:
        """Sample a goal and an obstacle field for the snakes in ``mask`` from their current pose."""
        if not mask.any():
            return
        goals = sample_goals(self.cfg, self.position[mask], self.heading[mask], self.rng)
        self.task.goal[mask] = goals
        self.task.new_task(mask)
        if self.snake.n_obstacles:
            field = obstacle_field(self.cfg, self.position[mask], goals, self.rng)
            self.obstacles[mask] = field
            self.physics.obstacles[mask, :, :2] = field
            self.physics.obstacles[mask, :, 2] = 0.0
        rho, theta = self._goal_geometry()
        self.rho[mask], self.theta[mask] = rho[mask], theta[mask]

    def _goal_geometry(self) -> tuple[np.ndarray, np.ndarray]:
        to_goal = self.task.goal - self.position
        rho = np.linalg.norm(to_goal, axis=1)
        theta = wrap_angle(np.arctan2(to_goal[:, 1], to_goal[:, 0]) - self.heading)
        return rho, theta

    def _nearest_obstacle(self) -> tuple[np.ndarray, np.ndarray]:
        if self.snake.n_obstacles == 0:
            return np.full(self.num_envs, np.inf), np.zeros(self.num_envs)
        diff = self.obstacles - self.position[:, None, :]
        dist = np.linalg.norm(diff, axis=-1) - self.cfg.obstacles.radius
        j = dist.argmin(axis=1)
        rows = np.arange(self.num_envs)
        angle = wrap_angle(np.arctan2(diff[rows, j, 1], diff[rows, j, 0]) - self.heading)
        return np.maximum(dist[rows, j], 0.0), angle

    def _reset_snakes(self, mask: np.ndarray) -> None:
        self.world.draw(mask)
        self.physics.reset(mask)
        count = int(mask.sum())
        self.cpg_state[torch.from_numpy(mask)] = self.cpg.initial_state(count, self.torch_rng)
        self.pressure[torch.from_numpy(mask)] = 0.0
        if self.actuation is not None:
            self.actuation.reset(mask, self._cpg[mask])
        qpos = self.physics.qpos
        self.position[mask] = qpos[mask, :2]
        self.heading[mask] = heading_of(qpos[mask])  # straight after a reset
        self.task.steps[mask] = 0
        self._new_tasks(mask)

    # ------------------------------------------------------------------ EnvBase API
    def _reset(self, tensordict: TensorDictBase | None, **kwargs) -> TensorDictBase:
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(self.num_envs).cpu().numpy().astype(bool)
        else:
            mask = np.ones(self.num_envs, dtype=bool)
        self._reset_snakes(mask)
        N, zeros, no = self.num_envs, np.zeros(self.num_envs), np.zeros(self.num_envs, dtype=bool)
        out = self._observe(np.zeros((N, 4 * (self.n + 1))), np.zeros((N, self.n)), np.zeros((N, self.n)), zeros,
                            zeros, np.zeros((N, 2)))
        out["velocity"], out["goal_velocity"], out["head_contact"] = np.zeros((N, 2)), zeros, no
        out.update(self.physics.zero_readings(N))
        out.update(self._flags(no, no, np.zeros(N, dtype=np.int64), no))
        out["is_init"] = mask
        out.update({"r_goal": zeros, "r_att": zeros, "r_rep": zeros,
                    **{f"r_{name}": zeros for name in self.reward_terms},
                    "tonic_input": np.full((self.num_envs, self.n), 0.5),
                    "kf": np.full((self.num_envs, 1), self.cfg.cpg.kf_max)})
        done = torch.zeros(self.num_envs, 1, dtype=torch.bool)
        return self._to_tensordict(out, done=done, terminated=done.clone(), truncated=done.clone())

    def _inputs(self, action: torch.Tensor) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """The action as (u_e [N, n], K_f [N, 1], the chamber commands [N, n] or None), clipped to their ranges."""
        act = action.detach().to(torch.float64).numpy()
        if self.cfg.actuation == "cpg":  # np.minimum/maximum: np.clip's Python wrapper costs more than the maths
            u_e = np.minimum(np.maximum(act[:, : self.n], 0.0), 1.0)
            kf = np.minimum(np.maximum(act[:, self.n:], self.cfg.cpg.kf_min), self.cfg.cpg.kf_max)
            return u_e, kf, None
        return np.full((self.num_envs, self.n), 0.5), np.full((self.num_envs, 1), np.nan), \
            np.minimum(np.maximum(act, -1.0), 1.0)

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

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action")
        if not np.isfinite(action.detach().numpy()).all():  # numpy's check costs a tenth of torch's here
            raise ValueError("action contains NaN or inf: every entry must be finite")
        u_e, kf, command = self._inputs(action)
        active = ~self.held if self.held.any() else None
        if self.actuation is not None:  # the window's torques are made on the device
            seed = int(torch.randint(2**31 - 1, (), generator=self.torch_rng))
            self.world.push(self.heading, ~self.held)
            touch, com_velocity, curvature_rad, psi_end = self.physics.step_actuated(
                self.cfg.substeps, u_e, kf, command, seed, active)
        else:
            torque, psi_end = self._window_torques(u_e, kf, command)
            self.world.push(self.heading, ~self.held)
            touch, com_velocity, curvature_rad = self.physics.step(torque, active)
        diverged = self.physics.diverged
        dt = self.cfg.control_dt

        qpos = self.physics.qpos
        velocity = com_velocity[:, :2]
        head_velocity = np.where(diverged[:, None], 0.0, (qpos[:, :2] - self.position) / dt)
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
        to_goal = (self.task.goal - self.position) / np.maximum(rho, 1e-9)[:, None]
        head_contact = touch[:, :4].sum(axis=1) > 0
        goal_velocity = (velocity * to_goal).sum(1)
        jammed, failure = update_rules(self.cfg, self.task, head_contact, goal_velocity, reached)
        self.task.steps += 1
        truncated = self.task.steps >= self.cfg.episode_steps

        if diverged.any():
            self.divergence_count += int(diverged.sum())
            self._reset_snakes(diverged)
            rho_dot[diverged] = theta_dot[diverged] = 0.0
            total[diverged] = 0.0
        ended = reached | (failure != FAILURE_NONE) if self.cfg.failures_end_tasks else reached
        self._new_tasks(ended & ~diverged)

        out = self._observe(touch, curvature_rad, psi_end, rho_dot, theta_dot, head_velocity)
        out["velocity"], out["goal_velocity"], out["head_contact"] = velocity, goal_velocity, head_contact
        out.update(self._flags(jammed, reached, failure, diverged))
        out["is_init"] = diverged
        out.update({"r_goal": r_goal, "r_att": r_att, "r_rep": r_rep, **extra, "tonic_input": u_e, "kf": kf})
        out["reward"] = total
        done = torch.from_numpy(truncated).unsqueeze(-1)
        return self._to_tensordict(out, done=done, terminated=torch.zeros_like(done), truncated=done.clone())

    # ------------------------------------------------------------------ outputs
    def _observe(self, touch, curvature_rad, psi, rho_dot, theta_dot, velocity) -> dict:
        kappa = curvature_rad / self.cfg.robot.link_length
        f = contact_vector(self.world.sense(touch))
        d_o, angle_o = self._nearest_obstacle()
        event = (np.linalg.norm(f, axis=1) > 0) | (d_o < self.cfg.event.detection_distance)
        goal = np.stack((self.rho, rho_dot, self.theta, theta_dot), axis=1)
        nearest = np.stack((np.minimum(d_o, self.cfg.obstacle_sensing_range), angle_o), axis=1)
        return {"goal": goal, "curvature": kappa, "contact": np.tanh(f / self.cfg.contact_scale),
                "nearest_obstacle": nearest, "contact_force": f, "cpg_output": psi,
                "head_position": self.position.copy(), "head_velocity": velocity,
                "goal_position": self.task.goal.copy(), "event": event, **self.physics.readings,
                **self.world.observed()}

    @staticmethod
    def _flags(jammed, reached, failure, diverged) -> dict:
        return {"jammed": jammed, "goal_reached": reached, "failure": failure, "diverged": diverged}

    def _to_tensordict(self, out: dict, **done) -> TensorDictBase:
        """One fresh tensor per key (float32, bool, or int64 for ``failure``), [N, width]."""
        data = {}
        for key, value in out.items():
            value = np.asarray(value)
            if value.ndim == 1:
                value = value[:, None]
            if value.dtype == np.bool_:
                data[key] = torch.from_numpy(np.array(value))
            elif key == "failure":
                data[key] = torch.from_numpy(value.astype(np.int64))
            else:
                data[key] = torch.from_numpy(value.astype(np.float32))
        data.update(done)
        return TensorDict(data, batch_size=self.batch_size)
