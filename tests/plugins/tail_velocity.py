"""A sensor defined outside snakerl: the tail body's velocity in its own frame, from a MuJoCo velocimeter on a site
the sensor adds. It is named only by its path in ``conf/env/test_tail_velocity.yaml`` (tests/test_extending.py)."""

from __future__ import annotations

import mujoco

from snakerl.robot.sensors import Sensor


def add(spec: mujoco.MjSpec, cfg) -> None:
    spec.body(f"body{cfg.robot.n_links}").add_site(name="tail_velocity", size=[0.005, 0, 0], rgba=[0, 0, 0, 0])
    spec.add_sensor(name="tail_velocity", type=mujoco.mjtSensor.mjSENS_VELOCIMETER, objtype=mujoco.mjtObj.mjOBJ_SITE,
                    objname="tail_velocity")


sensor = Sensor(add=add, scale=lambda cfg: [0.1, 0.1, 0.1])  # m/s: the snake moves at centimetres a second
