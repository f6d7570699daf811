"""Structured configs for every Hydra node, registered with Hydra's ConfigStore.

The YAML files under ``configs/`` hold the values (and the reasons for them); these dataclasses hold the
types and the checks. OmegaConf rejects a wrong type when a config is composed; ``__post_init__`` checks
values when the config is turned into objects (``to_object``), which every entry point and ``make_env`` do.
A failed check raises :class:`ConfigError`, whose one-line message names the field and the allowed values.
"""

from __future__ import annotations

import importlib.util
import math
import re
import warnings
from dataclasses import dataclass, field
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

ROLES = ("free", "train", "test")  # the scenario roles of the pipeline (ScenariosConfig)
ACTUATIONS = ("cpg", "direct")
PLAYERS = ("R2", "C1")
DEVICES = ("cpu",)  # the env, the networks and the learners all run on the CPU
RESUME = ("check", "force")
EXPORT_FORMATS = ("onnx", "pt2")  # experiments/export.py: onnxruntime without torch, or a torch.export package
MAX_TORQUE = 1.0  # N m: measured, 1 N m already makes 3.5% of random-action steps diverge, 5 N m half of them
MAX_FRAMES_PER_BATCH = 2**20  # one batch is held in memory (about 1 kB a frame)
MAX_NUM_ENVS = 4096


class ConfigError(ValueError):
    """A config value outside its allowed range; the message names the field."""


def _check(condition: bool, name: str, allowed: str, value: Any) -> None:
    if not condition:
        raise ConfigError(f"{name}={value!r} is invalid: allowed {allowed}")


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _positive(name: str, value: float, high: float = math.inf) -> None:
    allowed = "a finite number > 0" if high == math.inf else f"a number in (0, {high}]"
    _check(_finite(value) and 0 < value <= high, name, allowed, value)


def _non_negative(name: str, value: float, high: float = math.inf) -> None:
    allowed = "a finite number >= 0" if high == math.inf else f"a number in [0, {high}]"
    _check(_finite(value) and 0 <= value <= high, name, allowed, value)


def _integer(name: str, value: int, low: int, high: int | None = None) -> None:
    allowed = f"an integer >= {low}" if high is None else f"an integer in [{low}, {high}]"
    _check(isinstance(value, int) and not isinstance(value, bool) and low <= value and (high is None or value <= high),
           name, allowed, value)


def _numbers(name: str, values: list, low: float = 0.0) -> None:
    """A non-empty list of finite numbers > ``low``."""
    values = list(values)
    _check(len(values) >= 1 and all(_finite(v) and v > low for v in values), name,
           f"a non-empty list of finite numbers > {low:g}", values)


@dataclass
class PneumaticsConfig:
    """Chamber model: first-order pressure lag, saturating pressure-to-torque map, pressure noise."""

    lag: float = 0.08  # s, pressure time constant
    max_torque: float = 0.2  # N m on each hinge of a link at full pressure
    saturation: float = 2.0  # shape of tanh(s p) / tanh(s): larger saturates earlier
    noise_std: float = 0.03  # std of the pressure noise, in units of full pressure

    def __post_init__(self) -> None:
        _positive("env.robot.pneumatics.lag", self.lag)
        _positive("env.robot.pneumatics.max_torque", self.max_torque, MAX_TORQUE)
        _positive("env.robot.pneumatics.saturation", self.saturation)
        _non_negative("env.robot.pneumatics.noise_std", self.noise_std, 1.0)


@dataclass
class RobotConfig:
    """Geometry, mass, joints and wheels of the n-link soft snake."""

    n_links: int = 4
    segments_per_link: int = 2
    link_length: float = 0.10
    body_length: float = 0.06
    body_width: float = 0.04
    body_height: float = 0.03
    body_mass: float = 0.10
    link_mass: float = 0.04
    bend_stiffness: float = 0.5  # N m / rad per hinge
    bend_damping: float = 0.02  # N m s / rad per hinge
    armature: float = 0.0005
    wheel_radius: float = 0.012
    wheel_friction: float = 1.0  # ground: sideways sliding of the wheels
    shell_friction: float = 0.3  # rigid bodies and wheels against the posts
    skin_friction: float = 1.0  # soft (silicone) links against the posts
    wheels_touch_obstacles: bool = False
    wheel_damping: float = 0.0001
    pneumatics: PneumaticsConfig = field(default_factory=PneumaticsConfig)

    def __post_init__(self) -> None:
        _integer("env.robot.n_links", self.n_links, 4, 32)
        _integer("env.robot.segments_per_link", self.segments_per_link, 1, 10)
        for name in ("link_length", "body_length", "body_width", "body_height", "body_mass", "link_mass",
                     "bend_stiffness", "wheel_radius", "wheel_friction", "shell_friction", "skin_friction"):
            _positive(f"env.robot.{name}", getattr(self, name))
        for name in ("bend_damping", "armature", "wheel_damping"):
            _non_negative(f"env.robot.{name}", getattr(self, name))


@dataclass
class CPGConfig:
    """Matsuoka oscillator chain (eq. 2); the values' sources are in configs/env/base.yaml."""

    tau_r: float = 0.7696
    tau_a: float = 1.7728
    a: float = 4.6062
    b: float = 10.0355
    w_head: float = 0.7844
    w_tail: float = 8.8669
    kf_min: float = 0.25
    kf_max: float = 1.0
    output_gain: float = 12.0

    def __post_init__(self) -> None:
        for name in ("tau_r", "tau_a", "a", "b", "kf_min", "kf_max", "output_gain"):
            _positive(f"env.cpg.{name}", getattr(self, name))
        _non_negative("env.cpg.w_head", self.w_head)
        _non_negative("env.cpg.w_tail", self.w_tail)
        _check(self.kf_min <= self.kf_max, "env.cpg.kf_min", f"a value <= env.cpg.kf_max ({self.kf_max})", self.kf_min)


@dataclass
class ObstacleConfig:
    """The posts of a task's field; ``layout`` names a layout of snakerl.arenas and the settings it reads."""

    enabled: bool = True
    layout: str = "grid"  # grid | random_posts | corridor (snakerl.arenas.LAYOUTS)
    rows: int = 3  # grid: rows across the path; corridor: posts per wall
    cols: int = 3  # grid: posts per row
    spacing: float = 0.08  # grid: free gap across the path; corridor: along a wall
    row_spacing: Optional[float] = None  # grid: free gap along the path (null: spacing)
    count: int = 9  # random_posts: posts
    min_gap: float = 0.08  # random_posts: least free gap between two posts
    extent: list[float] = field(default_factory=lambda: [0.6, 0.6])  # random_posts: [along, across] m
    width: float = 0.3  # corridor: free width between the walls
    radius: float = 0.02
    noise_std: float = 1.0
    noise_clip: float = 0.01
    field_position: float = 0.5

    def __post_init__(self) -> None:
        _check(isinstance(self.layout, str) and self.layout.isidentifier(), "env.obstacles.layout",
               "a registered layout's name (grid|random_posts|corridor)", self.layout)
        _integer("env.obstacles.rows", self.rows, 1, 100)
        _integer("env.obstacles.cols", self.cols, 1, 100)
        _integer("env.obstacles.count", self.count, 1, 1000)
        _positive("env.obstacles.spacing", self.spacing)
        if self.row_spacing is not None:
            _positive("env.obstacles.row_spacing", self.row_spacing)
        _non_negative("env.obstacles.min_gap", self.min_gap)
        _check(len(self.extent) == 2 and all(_finite(v) and v > 0 for v in self.extent), "env.obstacles.extent",
               "a list of 2 finite numbers > 0 ([along, across] m)", list(self.extent))
        _positive("env.obstacles.width", self.width)
        _positive("env.obstacles.radius", self.radius)
        _non_negative("env.obstacles.noise_std", self.noise_std)
        _non_negative("env.obstacles.noise_clip", self.noise_clip)
        _check(_finite(self.field_position) and 0.0 < self.field_position < 1.0, "env.obstacles.field_position", "a number in (0, 1)", self.field_position)


@dataclass
class GoalConfig:
    distance: float = 1.5
    angle_min_deg: float = 0.0
    angle_max_deg: float = 60.0
    accept_radii: list[float] = field(default_factory=lambda: [0.3, 0.2, 0.1])
    level: int = 0

    def __post_init__(self) -> None:
        _positive("env.goal.distance", self.distance)
        _check(_finite(self.angle_min_deg) and _finite(self.angle_max_deg)
               and 0 <= self.angle_min_deg <= self.angle_max_deg <= 180, "env.goal.angle_min_deg/angle_max_deg",
               "0 <= angle_min_deg <= angle_max_deg <= 180", (self.angle_min_deg, self.angle_max_deg))
        radii = list(self.accept_radii)
        _numbers("env.goal.accept_radii", radii)
        _check(all(a > b for a, b in zip(radii, radii[1:])), "env.goal.accept_radii", "a strictly decreasing list", radii)
        _integer("env.goal.level", self.level, 0, len(radii) - 1)


@dataclass
class RewardConfig:
    w_goal: float = 1.0
    w_att: float = 1.0
    w_rep: float = 1.0
    k_att: float = 1.0
    k_rep: float = 1.0e-6
    rho_0: float = 0.06
    terms: dict[str, float] = field(default_factory=dict)  # registered extra terms (snakerl.env.reward) -> weight

    def __post_init__(self) -> None:
        for name in ("w_goal", "w_att", "w_rep", "k_att", "k_rep"):
            _non_negative(f"env.reward.{name}", getattr(self, name))
        _positive("env.reward.rho_0", self.rho_0)
        for name, weight in self.terms.items():
            _check(_finite(weight), f"env.reward.terms.{name}", "a finite weight", weight)


@dataclass
class EventConfig:
    detection_distance: float = 0.08

    def __post_init__(self) -> None:
        _non_negative("env.event.detection_distance", self.detection_distance)


@dataclass
class JamConfig:
    v0: float = 0.02
    jam_time: float = 0.3
    starvation_time: float = 0.9
    missing_steps: int = 60

    def __post_init__(self) -> None:
        _positive("env.jam.v0", self.v0)
        _positive("env.jam.jam_time", self.jam_time)
        _positive("env.jam.starvation_time", self.starvation_time)
        _integer("env.jam.missing_steps", self.missing_steps, 1)


BACKENDS = ("mujoco", "warp")


@dataclass
class PhysicsConfig:
    """Which engine steps the snakes: MuJoCo's C engine on CPU threads, or mujoco_warp (docs/physics_backends.md)."""

    backend: str = "mujoco"  # mujoco: mujoco.rollout (float64); warp: mujoco_warp, all snakes as one batch (float32)
    device: str = "cpu"  # warp: the Warp device, cpu or cuda[:N]
    nconmax: int = 32  # warp: contacts allocated per snake (10 wheels on the ground, the rest for posts)
    njmax: int = 128  # warp: constraint rows per snake (4 per contact with the pyramidal cone)

    def __post_init__(self) -> None:
        _check(self.backend in BACKENDS, "env.physics.backend", "|".join(BACKENDS), self.backend)
        _check(isinstance(self.device, str) and re.fullmatch(r"cpu|cuda(:\d+)?", self.device) is not None,
               "env.physics.device", "cpu|cuda|cuda:N", self.device)
        _integer("env.physics.nconmax", self.nconmax, 16, 4096)
        _integer("env.physics.njmax", self.njmax, 64, 16384)
        _check(self.backend != "warp" or importlib.util.find_spec("mujoco_warp") is not None, "env.physics.backend",
               'mujoco, or warp with mujoco_warp installed (pip install -e ".[warp]")', self.backend)


RANDOMIZED = {  # env.randomize range -> (least low, whether low may equal it, greatest high)
    "lag": (0.0, False, math.inf),  # pneumatic lag, s
    "shell_friction": (0.0, False, math.inf),  # snake-post friction: the rigid bodies' (and wheels') coefficient
    "wheel_friction": (0.0, False, math.inf),  # wheel-ground friction
    "link_mass": (0.0, False, math.inf),  # scale of each soft link's mass and inertia (one draw per link)
    "max_torque": (0.0, False, MAX_TORQUE),  # chamber torque at full pressure, N m
    "noise_std": (0.0, True, 1.0),  # chamber pressure noise, fraction of full pressure
    "touch_noise": (0.0, True, math.inf),  # std of the noise on each touch reading, N
    "touch_threshold": (0.0, True, math.inf),  # a touch reading at or below it reads 0, N
    "push_speed": (0.0, True, math.inf),  # lateral velocity change of a push, m/s
}


@dataclass
class RandomizeConfig:
    """Per-snake domain randomisation (snakerl.env.randomize): each range [low, high] is drawn per snake at its
    reset, uniformly (log-uniformly for the names in ``log_uniform``); a null range keeps the nominal value, and
    with ``enabled`` false nothing is drawn: the nominal world, bit for bit."""

    enabled: bool = False
    lag: Optional[list[float]] = field(default_factory=lambda: [0.04, 0.25])
    shell_friction: Optional[list[float]] = field(default_factory=lambda: [0.3, 1.0])
    wheel_friction: Optional[list[float]] = field(default_factory=lambda: [0.7, 1.3])
    link_mass: Optional[list[float]] = field(default_factory=lambda: [0.8, 1.25])
    max_torque: Optional[list[float]] = field(default_factory=lambda: [0.16, 0.24])
    noise_std: Optional[list[float]] = field(default_factory=lambda: [0.0, 0.06])
    touch_noise: Optional[list[float]] = field(default_factory=lambda: [0.0, 0.01])
    touch_threshold: Optional[list[float]] = field(default_factory=lambda: [0.03, 0.1])
    push_speed: Optional[list[float]] = field(default_factory=lambda: [0.05, 0.15])
    push_rate: float = 0.0  # pushes per second and snake (0: none); each one's side is drawn at random
    log_uniform: list[str] = field(default_factory=lambda: ["lag", "link_mass"])

    def __post_init__(self) -> None:
        for name, (least, closed, greatest) in RANDOMIZED.items():
            values = getattr(self, name)
            if values is None:
                continue
            values = list(values)
            low_ok = len(values) == 2 and all(_finite(v) for v in values) and (
                values[0] >= least if closed else values[0] > least)
            _check(low_ok and values[0] <= values[1] <= greatest, f"env.randomize.{name}",
                   f"null or [low, high] with {least:g} {'<=' if closed else '<'} low <= high"
                   + ("" if greatest == math.inf else f" <= {greatest:g}"), values)
        _non_negative("env.randomize.push_rate", self.push_rate)
        for name in self.log_uniform:
            _check(name in RANDOMIZED, "env.randomize.log_uniform", f"names of {'|'.join(RANDOMIZED)}", name)
            values = getattr(self, name)
            _check(values is None or values[0] > 0, f"env.randomize.{name}",
                   "a range with low > 0 (it is in env.randomize.log_uniform)", values)


@dataclass
class EnvConfig:
    scenario: str = "free"
    actuation: str = "cpg"
    control_dt: float = 0.1
    physics_dt: float = 0.01
    episode_steps: int = 1000
    num_threads: int = 2
    contact_scale: float = 1.0  # N: f is observed as tanh(f / contact_scale)
    obstacle_sensing_range: float = 1.0  # m: d_o is clipped to this in the observation
    failures_end_tasks: bool = True  # False: starvation/missing are flagged but the task goes on (evaluation)
    robot: RobotConfig = field(default_factory=RobotConfig)
    cpg: CPGConfig = field(default_factory=CPGConfig)
    obstacles: ObstacleConfig = field(default_factory=ObstacleConfig)
    goal: GoalConfig = field(default_factory=GoalConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    event: EventConfig = field(default_factory=EventConfig)
    jam: JamConfig = field(default_factory=JamConfig)
    sensors: dict[str, Optional[str]] = field(default_factory=dict)  # name -> null (snakerl.robot.sensors) or a path
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    randomize: RandomizeConfig = field(default_factory=RandomizeConfig)

    def __post_init__(self) -> None:
        for name in self.sensors:
            _check(name.isidentifier(), "env.sensors", "sensor names (letters, digits, _)", name)
        _check(isinstance(self.scenario, str) and self.scenario.isidentifier(), "env.scenario",
               "the scenario's name (letters, digits, _)", self.scenario)
        _check(self.actuation in ACTUATIONS, "env.actuation", "|".join(ACTUATIONS), self.actuation)
        _positive("env.physics_dt", self.physics_dt)
        _positive("env.control_dt", self.control_dt)
        ratio = self.control_dt / self.physics_dt
        _check(abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1, "env.control_dt",
               f"a positive multiple of env.physics_dt ({self.physics_dt})", self.control_dt)
        _integer("env.episode_steps", self.episode_steps, 1)
        _integer("env.num_threads", self.num_threads, 1, 256)
        _positive("env.contact_scale", self.contact_scale)
        _positive("env.obstacle_sensing_range", self.obstacle_sensing_range)

    @property
    def substeps(self) -> int:
        return int(round(self.control_dt / self.physics_dt))


@dataclass
class MixingConfig:
    """Eq. (4)'s weights: on triggered steps u = w1 u1 + w2 u2."""

    w1: float = 0.5
    w2: float = 0.5

    def __post_init__(self) -> None:
        _check(_finite(self.w1) and 0 < self.w1 < 1, "controller.mixing.w1", "a number in (0, 1)", self.w1)
        _check(_finite(self.w2) and 0 < self.w2 < 1, "controller.mixing.w2", "a number in (0, 1)", self.w2)
        _check(abs(self.w1 + self.w2 - 1) < 1e-6, "controller.mixing.w1+w2", "w1 + w2 == 1", self.w1 + self.w2)


@dataclass
class ControllerConfig:
    """The controller a stage builds: ``name`` is registered in snakerl.controllers.CONTROLLERS, or ``_target_``
    names a callable outside the package returning its ControllerSpec. The rest are the paper's controllers'
    settings; ``params`` holds a plugin controller's own."""

    name: str = "contact_aware"
    _target_: Optional[str] = None
    params: dict[str, Any] = field(default_factory=dict)
    hidden: int = 128
    layers: int = 4  # linear layers per network: 3 hidden of `hidden` units and the output layer
    kf_options: list[float] = field(default_factory=lambda: [0.25, 0.5, 1.0])
    init_log_std: float = -2.0
    r2_init_log_std: Optional[float] = None  # R2's initial tonic noise (log std); None: init_log_std
    c1_min_termination: float = 0.02  # floor of C1's switching probability while sampling (0: plain beta)
    r2_reflex_gain: Optional[float] = None  # R2's head mean + k (-tanh f1), k learnable from this; None: no term
    c1_extra_inputs: list[str] = field(default_factory=list)  # env keys C1 reads after its own (e.g. cpg_output)
    mixing: MixingConfig = field(default_factory=MixingConfig)

    def __post_init__(self) -> None:
        _check(isinstance(self.name, str) and self.name.isidentifier(), "controller.name",
               "a registered controller's name (letters, digits, _)", self.name)
        _integer("controller.hidden", self.hidden, 1, 4096)
        _integer("controller.layers", self.layers, 2, 16)
        _numbers("controller.kf_options", self.kf_options)
        _check(_finite(self.init_log_std) and -10 <= self.init_log_std <= 2, "controller.init_log_std",
               "a number in [-10, 2]", self.init_log_std)
        _check(self.r2_init_log_std is None or (_finite(self.r2_init_log_std) and -10 <= self.r2_init_log_std <= 2),
               "controller.r2_init_log_std", "null or a number in [-10, 2]", self.r2_init_log_std)
        _check(_finite(self.c1_min_termination) and 0 <= self.c1_min_termination < 1, "controller.c1_min_termination",
               "a number in [0, 1)", self.c1_min_termination)
        _check(self.r2_reflex_gain is None or (_finite(self.r2_reflex_gain) and -10 <= self.r2_reflex_gain <= 10),
               "controller.r2_reflex_gain", "null or a number in [-10, 10]", self.r2_reflex_gain)
        keys = list(self.c1_extra_inputs)
        _check(all(isinstance(k, str) for k in keys) and len(set(keys)) == len(keys), "controller.c1_extra_inputs",
               "a list of distinct observation names", self.c1_extra_inputs)


@dataclass
class PPOConfig:
    """Hyperparameters of one PPO/PPOC learner."""

    lr: float = 5.0e-4
    gamma: float = 0.99
    lmbda: float = 0.95
    clip_epsilon: float = 0.2
    entropy_coef: float = 0.001
    critic_coef: float = 0.5
    epochs: int = 6
    minibatch_size: int = 512
    max_grad_norm: float = 0.5
    deliberation_cost: float = 0.01  # PPOC: margin added to the option advantage in beta's gradient
    option_entropy_coef: float = 0.01

    def __post_init__(self) -> None:
        _positive("algo.ppo.lr", self.lr, 1.0)
        _positive("algo.ppo.gamma", self.gamma, 1.0)
        _non_negative("algo.ppo.lmbda", self.lmbda, 1.0)
        _check(_finite(self.clip_epsilon) and 0 < self.clip_epsilon < 1, "algo.ppo.clip_epsilon", "a number in (0, 1)",
               self.clip_epsilon)
        _positive("algo.ppo.max_grad_norm", self.max_grad_norm)
        for name in ("entropy_coef", "critic_coef", "option_entropy_coef"):
            _non_negative(f"algo.ppo.{name}", getattr(self, name))
        _check(_finite(self.deliberation_cost), "algo.ppo.deliberation_cost", "a finite number", self.deliberation_cost)
        _integer("algo.ppo.epochs", self.epochs, 1, 1000)
        _integer("algo.ppo.minibatch_size", self.minibatch_size, 1)


@dataclass
class FictitiousPlayConfig:
    """Algorithm 1: macro-iterations, stopping thresholds and phase budgets."""

    max_rounds: int = 2  # N
    epsilon: float = 10.0  # the loop stops once the 95% interval of V^i - V^{i-1} lies inside +-epsilon
    phase_epsilon: list[float] = field(default_factory=lambda: [1.0, 1.0])  # per player (R2, C1)
    phase_patience: int = 3  # iterations whose reward change must stay below the phase epsilon
    phase_budget_frames: list[int] = field(default_factory=lambda: [450_000, 450_000])  # per player (R2, C1)
    first_player: str = "R2"
    eval_frames: int = 40_000

    def __post_init__(self) -> None:
        _integer("algo.fp.max_rounds", self.max_rounds, 1)
        _non_negative("algo.fp.epsilon", self.epsilon)
        _integer("algo.fp.phase_patience", self.phase_patience, 1)
        _integer("algo.fp.eval_frames", self.eval_frames, 1)
        _check(self.first_player in PLAYERS, "algo.fp.first_player", "|".join(PLAYERS), self.first_player)
        _check(len(self.phase_epsilon) == 2 and all(_finite(e) and e >= 0 for e in self.phase_epsilon),
               "algo.fp.phase_epsilon", "a list of 2 finite numbers >= 0 (R2, C1)", list(self.phase_epsilon))
        _check(len(self.phase_budget_frames) == 2 and all(b > 0 for b in self.phase_budget_frames),
               "algo.fp.phase_budget_frames", "a list of 2 integers > 0 (R2, C1)", list(self.phase_budget_frames))


@dataclass
class AlgoConfig:
    ppo: PPOConfig = field(default_factory=PPOConfig)
    fp: FictitiousPlayConfig = field(default_factory=FictitiousPlayConfig)
    curriculum_success: float = 0.8  # success rate over a window that moves goal.level one step smaller

    def __post_init__(self) -> None:
        _non_negative("algo.curriculum_success", self.curriculum_success, 1.0)


@dataclass
class BudgetConfig:
    """How much compute a run gets; `smoke` is for tests, `paper` makes the results."""

    name: str = "paper"  # the YAML's name: evaluation says when the controllers it meets were trained on `smoke`
    num_envs: int = 32
    frames_per_batch: int = 4096
    pretrain_frames: int = 1_500_000
    vanilla_frames: int = 1_500_000
    train_frames: int = 1_500_000  # stage=train: a registered controller trained alone
    checkpoint_every: int = 10  # iterations per segment; a checkpoint ends each segment
    eval_tests: int = 100
    eval_max_steps: int = 1200  # control steps an evaluation task may take before it counts as failed

    def __post_init__(self) -> None:
        _check(isinstance(self.name, str) and self.name.isidentifier(), "budget.name",
               "the budget's name (letters, digits, _)", self.name)
        _integer("budget.num_envs", self.num_envs, 1, MAX_NUM_ENVS)
        _integer("budget.frames_per_batch", self.frames_per_batch, 1, MAX_FRAMES_PER_BATCH)
        _integer("budget.eval_tests", self.eval_tests, 1, MAX_NUM_ENVS)
        for name in ("pretrain_frames", "vanilla_frames", "train_frames", "checkpoint_every", "eval_max_steps"):
            _integer(f"budget.{name}", getattr(self, name), 1)
        _check(self.frames_per_batch % self.num_envs == 0, "budget.frames_per_batch",
               f"a multiple of budget.num_envs ({self.num_envs})", self.frames_per_batch)


COLLECTORS = ("local", "ray")


@dataclass
class CollectorConfig:
    """Where a run collects its data (configs/collector/): in the trainer's process, or on Ray workers."""

    name: str = "local"  # local: torchrl Collector; ray: torchrl RayCollector over `workers` remote actors
    workers: int = 2  # ray: remote collectors, each stepping budget.num_envs / workers snakes
    cpus_per_worker: int = 1  # ray: CPUs each worker reserves (also its MuJoCo threads)
    address: Optional[str] = None  # ray: null starts a local Ray instance; "auto" or "HOST:PORT" joins a cluster
    num_cpus: Optional[int] = None  # ray, local instance only: CPUs it offers (null: all the machine's)
    object_store_mb: int = 200  # ray, local instance only: object store size in MB

    def __post_init__(self) -> None:
        _check(self.name in COLLECTORS, "collector.name", "|".join(COLLECTORS), self.name)
        for name in ("workers", "cpus_per_worker", "object_store_mb"):
            value = getattr(self, name)
            _check(isinstance(value, int) and value >= 1, f"collector.{name}", "an integer >= 1", value)
        _check(self.num_cpus is None or (isinstance(self.num_cpus, int) and self.num_cpus >= 1), "collector.num_cpus",
               "null or an integer >= 1", self.num_cpus)


LOGGERS = ("csv", "tensorboard", "wandb", "none")
LOGGERS_WITH_PACKAGE = ("tensorboard", "wandb")  # backends whose package (of the same name) torchrl does not bring


@dataclass
class LoggerConfig:
    """Where the training scalars stream, a batch at a time (configs/logger/): torchrl's get_logger backends."""

    name: str = "csv"  # csv | tensorboard | wandb: torchrl's CSVLogger, TensorboardLogger, WandbLogger; none: off
    project: str = "snakerl"  # wandb: the project the runs go to

    def __post_init__(self) -> None:
        _check(self.name in LOGGERS, "logger.name", "|".join(LOGGERS), self.name)
        _check(self.name not in LOGGERS_WITH_PACKAGE or importlib.util.find_spec(self.name) is not None,
               "logger.name", f"a backend whose package is installed (pip install {self.name}), or csv|none", self.name)
        _check(isinstance(self.project, str) and self.project != "", "logger.project", "a W&B project name",
               self.project)


@dataclass
class ScenariosConfig:
    """Which scenario (a YAML under configs/env/) plays each role: every stage runs in its role's scenario."""

    free: str = "free"  # pretraining and the vanilla baseline
    train: str = "train"  # fictitious play, the single players, stage=train
    test: str = "test"  # evaluation, its figures and recordings

    def __post_init__(self) -> None:
        for role in ROLES:
            value = getattr(self, role)
            _check(isinstance(value, str) and value.isidentifier(), f"scenarios.{role}",
                   "the name of a YAML under configs/env/", value)


@dataclass
class GridConfig:
    """The worlds experiments/robustness.py evaluates a run in: every pneumatic lag with every snake-post friction."""

    lag: list[float] = field(default_factory=lambda: [0.04, 0.08, 0.15, 0.25])  # env.robot.pneumatics.lag, s
    friction: list[float] = field(default_factory=lambda: [0.3, 0.6, 1.0])  # env.robot.shell_friction

    def __post_init__(self) -> None:
        _numbers("grid.lag", self.lag)
        _numbers("grid.friction", self.friction)
        for name in ("lag", "friction"):
            values = list(getattr(self, name))
            _check(len(set(values)) == len(values), f"grid.{name}", "a list without repeated values", values)


@dataclass
class Config:
    seed: int = 0
    stage: str = "pipeline"
    run_dir: Optional[str] = None  # default: Hydra's output directory
    device: str = "cpu"
    env: EnvConfig = MISSING
    controller: ControllerConfig = MISSING
    algo: AlgoConfig = MISSING
    budget: BudgetConfig = MISSING
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    scenarios: ScenariosConfig = field(default_factory=ScenariosConfig)
    # free-form inputs of the evaluation/record scripts
    tests: Optional[int] = None  # evaluate/record: number of tasks (default budget.eval_tests)
    out: Optional[str] = None  # evaluate: metrics directory; record: the .rrd file
    versus: Optional[str] = None  # evaluate/robustness: another run or sweep whose paper rows meet the same tasks
    steps: Optional[int] = None  # record: control steps to record
    grid: GridConfig = field(default_factory=GridConfig)  # robustness: the worlds of the map (configs/grid/)
    resume: str = "check"  # train: "force" resumes a run directory whose recorded settings differ (run.json notes it)
    format: Optional[str] = None  # export: onnx | pt2 (check=true: both when unset)
    check: bool = False  # export: drive the env with the exported file beside the eager policy (docs/export.md)

    def __post_init__(self) -> None:
        _check(isinstance(self.stage, str) and self.stage.isidentifier(), "stage",
               "pipeline|evaluate or a registered stage's name", self.stage)
        _integer("seed", self.seed, 0)
        _check(self.device in DEVICES, "device", "|".join(DEVICES), self.device)
        _check(self.resume in RESUME, "resume", "|".join(RESUME), self.resume)
        if self.tests is not None:
            _integer("tests", self.tests, 1, MAX_NUM_ENVS)
        if self.steps is not None:
            _integer("steps", self.steps, 1)
        for name in ("run_dir", "out", "versus"):
            _check(getattr(self, name) != "", name, "a path (or leave it unset)", getattr(self, name))
        if self.format is not None:
            _check(self.format in EXPORT_FORMATS, "format", "|".join(EXPORT_FORMATS), self.format)


# configs/hydra/launcher/submitit_{local,slurm}.yaml share their names with hydra-submitit-launcher's schemas, so
# that `hydra/launcher=submitit_slurm` picks the project's settings and Hydra checks them against the plugin's
# schema; Hydra 1.3 still does this ("automatic schema matching") but warns that it is deprecated.
warnings.filterwarnings("ignore", message=r"\s*'hydra/launcher/submitit_(local|slurm)' is validated against")


def register() -> None:
    """Register the schemas; each YAML node names its schema in its defaults list."""
    cs = ConfigStore.instance()
    cs.store(name="config_schema", node=Config)
    cs.store(group="env", name="env_schema", node=EnvConfig)
    cs.store(group="controller", name="controller_schema", node=ControllerConfig)
    cs.store(group="algo", name="algo_schema", node=AlgoConfig)
    cs.store(group="budget", name="budget_schema", node=BudgetConfig)
    cs.store(group="collector", name="collector_schema", node=CollectorConfig)
    cs.store(group="logger", name="logger_schema", node=LoggerConfig)
    cs.store(group="grid", name="grid_schema", node=GridConfig)


def to_object(cfg: DictConfig | Any, schema: type | None = None) -> Any:
    """Turn a (possibly untyped) DictConfig into checked dataclass objects; raises ConfigError."""
    if isinstance(cfg, DictConfig):
        if schema is not None:
            cfg = OmegaConf.merge(OmegaConf.structured(schema), cfg)
        return OmegaConf.to_object(cfg)
    return cfg


register()
