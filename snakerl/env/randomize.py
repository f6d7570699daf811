"""Per-snake domain randomisation (``env.randomize``): each snake's world is drawn at its reset and held for its
episode.

What a draw sets, and where:

- physical values, in the snake's own copy of the compiled model (``mujoco.rollout`` steps snake i with model
  i; mujoco_warp gets them as per-world rows of its batched model fields): the rigid bodies' and wheels' friction against the posts (the posts carry 0 and MuJoCo takes the larger
  coefficient, so the shell's is the snake-post friction), the ground's against the wheels (each wheel geom
  carries min(shell, ground), as snakerl.robot.builder sets it, so the ground's value rules the wheels'
  sliding), each soft link's mass and inertia (one scale per link, then ``mj_setConst`` recomputes what the
  compiler derives from them) and the chamber torque at full pressure (the actuators' gear: the pneumatics
  command at most the nominal torque, the gear scales it to the drawn one);
- the pneumatic lag and pressure noise, as per-snake arrays of :class:`~snakerl.robot.pneumatics.Pneumatics`;
- the touch sensors' noise and dead band, on the readings the snake observes (``contact``, ``contact_force``,
  ``event``); the task rules (head contact of the jam detector) and the reward terms keep the true contacts;
- pushes: at the start of a control step, with probability ``push_rate * control_dt``, the whole snake's
  velocity changes by the drawn push speed to the left or right of its heading (a kick of the root's free joint,
  which carries the whole chain).

Every draw comes from a generator of its own, seeded from the env seed, so the env's other streams (goals,
fields, CPG starts, pressure noise) are those of the nominal world; with randomisation off nothing here runs.
The draws are observation keys ``world_<name>`` (``WORLD_KEYS``), one row per snake, on every step.
"""

from __future__ import annotations

import copy

import mujoco
import numpy as np
import torch
from torchrl.data import Unbounded

from snakerl.config import RANDOMIZED, EnvConfig
from snakerl.env.arrays import TorchDraws, namespace
from snakerl.robot.batch import BatchPhysics
from snakerl.robot.builder import SnakeModel
from snakerl.robot.pneumatics import Pneumatics, lag_alpha

WORLD_KEYS = {name: f"world_{name}" for name in RANDOMIZED}
PHYSICAL = ("shell_friction", "wheel_friction", "link_mass", "max_torque")  # set in each snake's model copy
STREAM = 0x5EED  # the world generator's stream, beside the env seed


class World:
    """The worlds of ``num_envs`` snakes: their draws (``values``, name -> [N, width]) and where they apply."""

    def __init__(self, cfg: EnvConfig, snake: SnakeModel, physics: BatchPhysics, pneumatics: Pneumatics,
                 num_envs: int):
        self.cfg = cfg.randomize
        self.enabled = self.cfg.enabled
        self.physics, self.pneumatics, self.dt = physics, pneumatics, cfg.physics_dt
        self.control_dt = cfg.control_dt
        r = cfg.robot
        nominal = {"lag": r.pneumatics.lag, "shell_friction": r.shell_friction, "wheel_friction": r.wheel_friction,
                   "link_mass": 1.0, "max_torque": r.pneumatics.max_torque, "noise_std": r.pneumatics.noise_std,
                   "touch_noise": 0.0, "touch_threshold": 0.0, "push_speed": 0.0}
        widths = {"link_mass": r.n_links}
        self.values = {name: np.full((num_envs, widths.get(name, 1)), float(value)) for name, value in nominal.items()}
        self.nominal_torque = r.pneumatics.max_torque
        self.models: list[mujoco.MjModel] = []
        if self.enabled and any(getattr(self.cfg, name) is not None for name in PHYSICAL):
            model = snake.model
            self.models = [copy.copy(model) for _ in range(num_envs)]
            physics.use_models(self.models)
            self._data = mujoco.MjData(model)
            self.shells = [model.geom(f"body{i}_shell").id for i in range(r.n_links + 1)]
            self.wheels = [model.body_geomadr[model.body(f"body{i}_wheel_{side}").id]
                           for i in range(r.n_links + 1) for side in "lr"]
            self.ground = model.geom("ground").id
            s = r.segments_per_link
            self.links = [list(snake.link_bodies[i * s:(i + 1) * s]) for i in range(r.n_links)]
            self.mass, self.inertia = model.body_mass.copy(), model.body_inertia.copy()

    def seed(self, seed: int, device=None) -> None:
        """The draws' generator for env seed ``seed``: a stream of its own, so no other stream moves. With a
        ``device`` (the rules run there) the touch sensors' noise comes from a torch generator of its own there."""
        self.rng = np.random.default_rng([seed, STREAM])
        self.device = device
        noise_seed = int(np.random.default_rng([seed, STREAM, 1]).integers(2**62))  # the draws' stream stays
        self.sensor_noise = self.rng if device is None else TorchDraws(noise_seed, device)
        self._device_values = None

    def draw(self, mask: np.ndarray) -> None:
        """New worlds for the snakes in ``mask`` (their reset), in ``RANDOMIZED`` order."""
        rows = np.flatnonzero(mask)
        if not self.enabled or not rows.size:
            return
        for name in RANDOMIZED:
            bounds = getattr(self.cfg, name)
            if bounds is None:
                continue
            low, high = bounds
            u = self.rng.random((rows.size, self.values[name].shape[1]))
            # low * (high / low) ** u and low + (high - low) u give exactly low where high == low
            logarithmic = name in self.cfg.log_uniform
            self.values[name][rows] = low * (high / low) ** u if logarithmic else low + (high - low) * u
        if self.cfg.lag is not None:
            alpha = [lag_alpha(lag, self.dt) for lag in self.values["lag"][:, 0]]
            self.pneumatics.alpha = np.array(alpha)[:, None, None]
        if self.cfg.noise_std is not None:
            self.pneumatics.noise_std = self.values["noise_std"][:, :, None, None]
        if self.models:
            for i in rows:
                self._apply(i)
            self.physics.models_changed()
        self._device_values = None

    def _apply(self, i: int) -> None:
        """Snake ``i``'s drawn physical values into its model copy."""
        m, v = self.models[i], {name: self.values[name][i] for name in PHYSICAL}
        shell, ground = v["shell_friction"][0], v["wheel_friction"][0]
        m.geom_friction[self.shells, 0] = shell
        m.geom_friction[self.wheels, 0] = min(shell, ground)
        m.geom_friction[self.ground, 0] = ground
        for bodies, scale in zip(self.links, v["link_mass"]):
            m.body_mass[bodies] = self.mass[bodies] * scale
            m.body_inertia[bodies] = self.inertia[bodies] * scale
        m.actuator_gear[:, 0] = v["max_torque"][0] / self.nominal_torque
        mujoco.mj_setConst(m, self._data)

    def push(self, heading: np.ndarray, active: np.ndarray) -> None:
        """Kick the snakes a push hits at this control step (drawn for every snake, applied to ``active`` ones)."""
        if not self.enabled or self.cfg.push_rate == 0.0:
            return
        n = heading.shape[0]
        hit = (self.rng.random(n) < self.cfg.push_rate * self.control_dt) & active
        side = np.where(self.rng.random(n) < 0.5, 1.0, -1.0)
        speed = side * self.values["push_speed"][:, 0]
        if not hit.any():
            return
        heading = np.asarray(torch.as_tensor(heading).cpu())  # a push writes the host's copy of the state
        start = self.physics.qvel_slice.start  # the root free joint: linear velocity (world frame) first
        state = self.physics.state  # warp's is a copy of the device's: written back whole
        state[hit, start] -= speed[hit] * np.sin(heading[hit])
        state[hit, start + 1] += speed[hit] * np.cos(heading[hit])
        self.physics.state = state

    def sense(self, touch: np.ndarray) -> np.ndarray:
        """The touch readings [N, 4(n+1)] as the snakes' noisy sensors with a dead band report them."""
        if not self.enabled or (self.cfg.touch_noise is None and self.cfg.touch_threshold is None):
            return touch
        xp, v = namespace(touch), self._values_here()
        noisy = xp.maximum(touch + v["touch_noise"] * self.sensor_noise.standard_normal(touch.shape), 0.0)
        return xp.where(noisy > v["touch_threshold"], noisy, 0.0)

    def specs(self, batch: torch.Size) -> dict:
        if not self.enabled:
            return {}
        return {key: Unbounded(shape=(*batch, self.values[name].shape[1]), dtype=torch.float32)
                for name, key in WORLD_KEYS.items()}

    def observed(self) -> dict:
        if not self.enabled:
            return {}
        values = self._values_here()
        return {key: values[name] if self.device is not None else values[name].copy() for name, key in WORLD_KEYS.items()}

    def _values_here(self) -> dict:
        """The draws where the rules run: ``values`` on the host, their copy on the device (made after a draw)."""
        if self.device is None:
            return self.values
        if self._device_values is None:
            self._device_values = {name: torch.as_tensor(v, device=self.device) for name, v in self.values.items()}
        return self._device_values
