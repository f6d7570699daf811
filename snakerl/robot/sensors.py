"""Sensors by registration: a named observation that the env reads from MuJoCo sensors it adds to the snake.

The paper's sensors (the touch sites, the links' curvature, the centre-of-mass velocity) stay in the builder. A
registered sensor's MuJoCo sensors come after them in ``sensordata``, so adding one moves no built-in address, and
no trained policy sees it: each policy reads only the observation keys it declares.

A scenario names its sensors in ``env.sensors``: ``{name: null}`` for one registered here, ``{name: path}`` for an
importable :class:`Sensor` (or a function returning one) outside the package. The env emits each as the key
``name``, its readings averaged over the control window (zeros at a reset and while a snake is held).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import mujoco

from snakerl.config import EnvConfig
from snakerl.registry import Registry


@dataclass(frozen=True)
class Sensor:
    """``add`` puts the sensor's MuJoCo sensors (and any sites they need) into the model spec; ``scale`` gives each
    entry's typical magnitude (its length is the observation's width), which a policy reading it divides by."""

    add: Callable[[mujoco.MjSpec, EnvConfig], None]
    scale: Callable[[EnvConfig], list[float]]


SENSORS: Registry[Sensor] = Registry("env.sensors", Sensor)


def sensors_of(cfg: EnvConfig) -> dict[str, Sensor]:
    """The scenario's sensors by name, importing those named by a path."""
    return {name: SENSORS.lookup(name, target, f"env.sensors.{name}") for name, target in cfg.sensors.items()}


def sensor_layout(cfg: EnvConfig) -> dict[str, list[float]]:
    """Each of the scenario's sensors' scales (see snakerl.env.snake_env.observation_layout for the built-in ones)."""
    return {name: [float(v) for v in sensor.scale(cfg)] for name, sensor in sensors_of(cfg).items()}


def _add_imu(spec: mujoco.MjSpec, cfg: EnvConfig) -> None:
    spec.body("body0").add_site(name="imu", size=[0.005, 0, 0], rgba=[0, 0, 0, 0])
    for name, kind in (("gyro", mujoco.mjtSensor.mjSENS_GYRO), ("accelerometer", mujoco.mjtSensor.mjSENS_ACCELEROMETER)):
        spec.add_sensor(name=f"imu_{name}", type=kind, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="imu")


# The head's IMU, as an onboard board would carry it: angular velocity (rad/s) and acceleration with gravity (m/s^2)
# in the head's frame.
SENSORS.register("imu", Sensor(add=_add_imu, scale=lambda cfg: [5.0] * 3 + [10.0] * 3))
