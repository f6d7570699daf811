"""Builds the soft snake's MuJoCo model from the config with MjSpec (no hand-written XML).

Head first along +x: rigid body 0 (free joint), soft link 1, rigid body 1, ..., soft link n, rigid body n.
A soft link is ``segments_per_link`` capsules joined by ``segments_per_link + 1`` stiff, damped hinges about
z; a fixed tendon sums the link's hinge angles, so one motor on the tendon applies the chamber's bending
torque to every hinge, and the tendon length over the link length is the link's curvature kappa_i (1/m,
positive when the link bends toward +y, to the snake's left). Every rigid body rides on two passive sphere
wheels whose hinges roll about the body's y axis: rolling along the body is free, sliding sideways fights
Coulomb friction. Only wheels touch the ground; bodies, links and (``wheels_touch_obstacles``) wheels touch
the obstacles (contype/conaffinity bits), which keeps the contact count, and the cost, low.

Friction is chosen per surface, not defaulted: MuJoCo gives a contact the larger friction of its two geoms,
so the ground carries ``wheel_friction`` (wheel sliding; the wheels' own value is lower), the posts carry 0 and
each snake surface carries its material's coefficient against them — ``shell_friction`` for the rigid bodies
and wheels, ``skin_friction`` for the silicone links.

Contact sensors: four touch sites per rigid body, one per quadrant seen from above —
A front-left, B front-right, C rear-left, D rear-right — so the diagonal pairs are (A, D) and (B, C).
Eq. (1) then gives f_{2i-1} = B - C and f_{2i} = D - A, one entry per diagonal: positive means a push on
the body's right side (-y), negative on its left; f_{2i-1} > 0 front-right, < 0 rear-left; f_{2i} > 0
rear-right, < 0 front-left.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from snakerl.arenas import obstacle_count
from snakerl.config import ConfigError, EnvConfig
from snakerl.env.arrays import namespace
from snakerl.robot.sensors import sensors_of

GROUND_BIT, BODY_BIT = 1, 2  # wheels collide with the ground, bodies, links (and wheels) with obstacles
SENSOR_QUADRANTS = {"A": (1, 1), "B": (1, -1), "C": (-1, 1), "D": (-1, -1)}  # (x sign, y sign)
PARKED = np.array([0.0, 0.0, -10.0])  # where unused obstacles wait, far below the ground plane


@dataclass(frozen=True)
class SnakeModel:
    """A compiled model and the addresses the env reads."""

    model: mujoco.MjModel
    n_links: int
    n_obstacles: int
    touch_slice: slice  # sensordata: 4 (n+1) touch values, body-major, in the order A, B, C, D
    curvature_slice: slice  # sensordata: n tendon lengths (rad); divide by link_length for kappa
    com_velocity_slice: slice  # sensordata: the whole snake's centre-of-mass velocity (m/s)
    head_body: int
    rigid_bodies: tuple[int, ...]
    link_bodies: tuple[int, ...]
    sensor_slices: dict[str, slice] = field(default_factory=dict)  # sensordata of each registered sensor, by name


def build_snake(cfg: EnvConfig) -> SnakeModel:
    """Compile the snake, wheels, sensors and obstacle slots described by ``cfg``."""
    r = cfg.robot
    spec = mujoco.MjSpec()
    spec.modelname = "soft_snake"
    spec.option.timestep = cfg.physics_dt
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL

    ground = spec.worldbody.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1])
    ground.contype, ground.conaffinity = 0, GROUND_BIT
    ground.friction = [r.wheel_friction, 0.005, 0.0001]

    z0 = r.wheel_radius + r.body_height / 2
    seg_len = r.link_length / r.segments_per_link
    seg_mass = r.link_mass / r.segments_per_link
    seg_radius = 0.45 * min(r.body_width, r.body_height)

    def add_hinge(body, name: str, x: float) -> None:
        body.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1], pos=[x, 0, 0],
                       stiffness=r.bend_stiffness, damping=r.bend_damping, armature=r.armature)

    def add_rigid(parent, i: int, pos: list[float]):
        body = parent.add_body(name=f"body{i}", pos=pos)
        shell = body.add_geom(name=f"body{i}_shell", type=mujoco.mjtGeom.mjGEOM_BOX,
                              size=[r.body_length / 2, r.body_width / 2, r.body_height / 2], mass=r.body_mass,
                              rgba=[0.85, 0.45, 0.2, 1], friction=[r.shell_friction, 0.005, 0.0001])
        shell.contype, shell.conaffinity = BODY_BIT, 0
        for side, y in (("l", 1), ("r", -1)):
            wheel = body.add_body(name=f"body{i}_wheel_{side}", pos=[0, y * r.body_width / 2, -r.body_height / 2])
            wheel.add_joint(name=f"body{i}_wheel_{side}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0],
                            damping=r.wheel_damping, armature=1e-6)
            g = wheel.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[r.wheel_radius, 0, 0], mass=0.005,
                               rgba=[0.2, 0.2, 0.2, 1],
                               friction=[min(r.shell_friction, r.wheel_friction), 0.005, 0.0001])
            g.contype, g.conaffinity = GROUND_BIT | (BODY_BIT if r.wheels_touch_obstacles else 0), 0
        for name, (sx, sy) in SENSOR_QUADRANTS.items():
            body.add_site(name=f"touch{i}_{name}", type=mujoco.mjtGeom.mjGEOM_BOX,
                          pos=[sx * r.body_length / 4, sy * r.body_width / 4, 0],
                          size=[r.body_length / 4 + 0.003, r.body_width / 4 + 0.003, r.body_height / 2 + 0.003],
                          rgba=[0, 0, 0, 0])
        return body

    body = add_rigid(spec.worldbody, 0, [0, 0, z0])
    body.add_freejoint(name="root")
    rigid, links, hinge_names = [body], [], []
    for i in range(1, r.n_links + 1):
        names = []
        x_front = -r.body_length / 2
        for k in range(r.segments_per_link):
            seg = body.add_body(name=f"link{i}_seg{k}", pos=[x_front, 0, 0])
            add_hinge(seg, f"link{i}_hinge{k}", 0.0)
            names.append(f"link{i}_hinge{k}")
            g = seg.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, -seg_len, 0, 0],
                             size=[seg_radius, 0, 0], mass=seg_mass, rgba=[0.3, 0.6, 0.9, 1],
                             friction=[r.skin_friction, 0.005, 0.0001])
            g.contype, g.conaffinity = BODY_BIT, 0
            links.append(seg)
            body, x_front = seg, -seg_len
        body = add_rigid(body, i, [x_front - r.body_length / 2, 0, 0])
        add_hinge(body, f"link{i}_hinge{r.segments_per_link}", r.body_length / 2)
        names.append(f"link{i}_hinge{r.segments_per_link}")
        rigid.append(body)
        hinge_names.append(names)

    for i, names in enumerate(hinge_names, start=1):
        tendon = spec.add_tendon(name=f"bend{i}")
        for name in names:
            tendon.wrap_joint(name, 1.0)
        act = spec.add_actuator(name=f"chamber{i}", target=f"bend{i}", trntype=mujoco.mjtTrn.mjTRN_TENDON)
        act.set_to_motor()
        act.ctrllimited = True
        act.ctrlrange = [-r.pneumatics.max_torque, r.pneumatics.max_torque]

    n_obstacles = obstacle_count(cfg.obstacles)
    for j in range(n_obstacles):
        ob = spec.worldbody.add_body(name=f"obstacle{j}", mocap=True, pos=PARKED.tolist())
        g = ob.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[cfg.obstacles.radius, 0.04, 0],
                        pos=[0, 0, 0.04], rgba=[0.5, 0.5, 0.5, 1], friction=[0, 0, 0])
        g.contype, g.conaffinity = 0, BODY_BIT

    for i in range(r.n_links + 1):
        for name in SENSOR_QUADRANTS:
            spec.add_sensor(name=f"touch{i}_{name}", type=mujoco.mjtSensor.mjSENS_TOUCH,
                            objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f"touch{i}_{name}")
    for i in range(1, r.n_links + 1):
        spec.add_sensor(name=f"curv{i}", type=mujoco.mjtSensor.mjSENS_TENDONPOS, objtype=mujoco.mjtObj.mjOBJ_TENDON,
                        objname=f"bend{i}")
    spec.add_sensor(name="com_velocity", type=mujoco.mjtSensor.mjSENS_SUBTREELINVEL, objtype=mujoco.mjtObj.mjOBJ_BODY,
                    objname="body0")
    added = {}
    for name, sensor in sensors_of(cfg).items():
        before = len(spec.sensors)
        sensor.add(spec, cfg)
        added[name] = ([s.name for s in spec.sensors[before:]], len(sensor.scale(cfg)))

    model = spec.compile()
    n_touch = 4 * (r.n_links + 1)
    return SnakeModel(
        model=model,
        n_links=r.n_links,
        n_obstacles=n_obstacles,
        touch_slice=slice(0, n_touch),
        curvature_slice=slice(n_touch, n_touch + r.n_links),
        com_velocity_slice=slice(n_touch + r.n_links, n_touch + r.n_links + 3),
        head_body=model.body("body0").id,
        rigid_bodies=tuple(model.body(f"body{i}").id for i in range(r.n_links + 1)),
        link_bodies=tuple(model.body(b.name).id for b in links),
        sensor_slices={name: _sensor_slice(model, name, *parts) for name, parts in added.items()},
    )


def _sensor_slice(model: mujoco.MjModel, name: str, mujoco_names: list[str], width: int) -> slice:
    """Where sensor ``name``'s readings lie in sensordata; its MuJoCo sensors must fill as many values as its scale."""
    sensors = [model.sensor(s) for s in mujoco_names]
    size = sum(int(s.dim[0]) for s in sensors)
    if not sensors or size != width:
        raise ConfigError(f"env.sensors.{name} is invalid: its MuJoCo sensors give {size} values and its scale "
                          f"{width}; allowed a sensor whose scale has one entry per value")
    start = int(sensors[0].adr[0])
    return slice(start, start + size)


def contact_vector(touch):
    """Eq. (1): touch [..., 4 (n+1)] in A, B, C, D order -> f [..., 2 (n+1)] = (B - C, D - A) per body (numpy or
    torch, snakerl.env.arrays)."""
    xp = namespace(touch)
    t = xp.reshape(touch, (*touch.shape[:-1], -1, 4))
    f = xp.stack((t[..., 1] - t[..., 2], t[..., 3] - t[..., 0]), axis=-1)
    return xp.reshape(f, (*touch.shape[:-1], -1))
