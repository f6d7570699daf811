"""Controllers as TensorDict modules, and the registry that makes a new controller one module and one YAML.

A controller registers a :class:`ControllerSpec` under the name its YAML gives (``controller.name``): how to
build its policy and networks, the players that learn it (each a loss over named networks and batch keys),
the env actuation it drives, the files its networks are saved in and what ``experiments/record.py`` logs of
it. The stages, the learners, the saved network names, the evaluation rows and the recordings follow from
that. A controller outside the package is named by ``_target_`` in its YAML: a callable returning its spec,
registered when a config first names it.

The paper's three: ``contact_aware`` (C1 + R2 + the linear tonic mixer), ``ppoc_cpg`` (C1 alone) and
``vanilla_ppo``. Each player's raw action and log-probability stay under its own keys (``c1_*``, ``r2_*``),
so either can learn while the other is frozen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Mapping

from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type

from snakerl.config import ControllerConfig, ConfigError, EnvConfig
from snakerl.controllers.c1 import C1_IN_KEYS, C1ArrivalValue, OptionCriticC1
from snakerl.controllers.mixing import TonicMixer
from snakerl.controllers.r2 import NeutralR2, make_r2
from snakerl.controllers.vanilla import make_vanilla
from snakerl.env.snake_env import readable_layout
from snakerl.registry import Registry
from snakerl.training.checkpoint import CheckpointError, load, load_into, save_atomic


@dataclass
class Controller:
    name: str
    policy: TensorDictModuleBase
    networks: dict[str, nn.Module]  # everything with parameters, by the name checkpoints use

    def __getitem__(self, key: str) -> nn.Module:
        return self.networks[key]


@dataclass(frozen=True)
class Player:
    """One learner of a controller: the loss that trains which networks, and the batch keys it reads."""

    name: str
    loss: str  # "ppo": torchrl's ClipPPOLoss over actor + critic; "ppoc": C1's option-critic loss (snakerl.losses)
    actor: str  # network names in Controller.networks
    critic: str | None = None  # ppo only (C1 holds its own option-value critic)
    action_key: str = "action"
    log_prob_key: str = "action_log_prob"
    value_key: str = "state_value"
    mask: str | None = None  # a boolean key: the policy terms count only those steps (R2: "event")


@dataclass(frozen=True)
class ControllerSpec:
    """What the framework needs to know of a controller."""

    build: Callable[[ControllerConfig, EnvConfig], Controller]
    players: tuple[Player, ...]
    actuation: str = "cpg"  # the env it drives: "cpg" (tonic inputs and K_f) or "direct" (chamber commands)
    files: Mapping[str, str] | None = None  # network name -> file in its stage directory; None: all in <name>.pt
    record_keys: Mapping[str, str] | None = None  # Rerun entity -> policy output logged per step by record.py

    def file_of(self, controller: str, network: str) -> str:
        return f"{controller}.pt" if self.files is None else self.files[network]

    def player(self, name: str) -> Player:
        for player in self.players:
            if player.name == name:
                return player
        raise ConfigError(f"player={name!r} is invalid: allowed {'|'.join(p.name for p in self.players)}")


CONTROLLERS: Registry[ControllerSpec] = Registry("controller", ControllerSpec)


def spec_of(cfg: ControllerConfig) -> ControllerSpec:
    """The spec of ``cfg.name``; a ``_target_`` not yet registered is imported and registered first."""
    return CONTROLLERS.lookup(cfg.name, cfg._target_, "controller._target_")


def build_controller(cfg: ControllerConfig, env_cfg: EnvConfig) -> Controller:
    return spec_of(cfg).build(cfg, env_cfg)


def save_networks(controller: Controller, stage_dir: Path) -> None:
    """Write the controller's final networks, grouped by file, as small state-dict files."""
    spec = CONTROLLERS[controller.name]
    files: dict[str, dict] = {}
    for name, net in controller.networks.items():
        files.setdefault(spec.file_of(controller.name, name), {})[name] = net.state_dict()
    for file, state in files.items():
        save_atomic(state, stage_dir / file)


def load_networks(controller: Controller, stage_dir: Path, names: list[str] | None = None) -> None:
    """Load ``names`` (default: every network) of ``controller`` from ``stage_dir``."""
    spec = CONTROLLERS[controller.name]
    for name in controller.networks if names is None else names:
        path = stage_dir / spec.file_of(controller.name, name)
        if not path.exists():
            raise ConfigError(f"run_dir has no {path}: allowed a run whose stage wrote it (run that stage first: "
                              "stage=pretrain etc.)")
        state = load(path)
        if not isinstance(state, dict) or name not in state:
            raise CheckpointError(f"{path} holds no {name!r} state dict; allowed a networks file written by snakerl")
        load_into(controller.networks[name], state[name], path)


class Deterministic(TensorDictModuleBase):
    """A policy that acts deterministically (mean tonic input; C1: its most likely option, switching when
    beta > 0.5) whatever exploration the caller asks for: what :func:`snakerl.load_controller` returns."""

    def __init__(self, module: TensorDictModuleBase):
        super().__init__()
        self.module = module
        self.in_keys, self.out_keys = module.in_keys, module.out_keys

    def forward(self, td):
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            return self.module(td)


def hold_r2_neutral(controller: Controller) -> TensorDictSequential:
    """The contact-aware policy with R2 replaced by :class:`NeutralR2` (the same C1 and mixer)."""
    if controller.name != "contact_aware":
        raise ValueError(f"hold_r2_neutral needs a contact_aware controller, got {controller.name}")
    c1, _, mixer = controller.policy.module
    return TensorDictSequential(c1, NeutralR2(), mixer)


# ---------------------------------------------------------------------------------------------- the paper's three
C1_PLAYER = Player("C1", "ppoc", actor="c1", value_key="c1_value")
R2_PLAYER = Player("R2", "ppo", actor="r2_actor", critic="r2_critic", action_key="r2_action",
                   log_prob_key="r2_log_prob", value_key="r2_value", mask="event")
VANILLA_PLAYER = Player("vanilla", "ppo", actor="vanilla_actor", critic="vanilla_critic")
C1_RECORD = {"c1/option": "option", "c1/termination": "beta", "c1/tonic": "tonic_c1", "mixer/tonic": "tonic_mixed"}


def _c1(cfg: ControllerConfig, env_cfg: EnvConfig) -> OptionCriticC1:
    layout = {k: v for k, v in readable_layout(env_cfg).items() if k not in C1_IN_KEYS}
    unknown = [k for k in cfg.c1_extra_inputs if k not in layout]
    if unknown:
        raise ConfigError(f"controller.c1_extra_inputs={list(cfg.c1_extra_inputs)} is invalid ({', '.join(unknown)}): "
                          f"allowed names from {'|'.join(layout)}")
    return OptionCriticC1(env_cfg.robot.n_links, list(cfg.kf_options), cfg.hidden, cfg.layers, cfg.init_log_std,
                          cfg.c1_min_termination, {k: layout[k] for k in cfg.c1_extra_inputs})


def build_contact_aware(cfg: ControllerConfig, env_cfg: EnvConfig) -> Controller:
    """C1, R2 and the mixer: ``TensorDictSequential(C1, R2, mixer)``."""
    c1 = _c1(cfg, env_cfg)
    r2_log_std = cfg.init_log_std if cfg.r2_init_log_std is None else cfg.r2_init_log_std
    r2_actor, r2_critic = make_r2(env_cfg.robot.n_links, cfg.hidden, cfg.layers, math.exp(r2_log_std),
                                  cfg.r2_reflex_gain)
    mixer = TonicMixer(cfg.mixing.w1, cfg.mixing.w2, use_r2=True)
    return Controller(cfg.name, TensorDictSequential(c1, r2_actor, mixer),
                      {"c1": c1, "r2_actor": r2_actor, "r2_critic": r2_critic})


def build_ppoc_cpg(cfg: ControllerConfig, env_cfg: EnvConfig) -> Controller:
    """C1 alone through the mixer (u = u1 everywhere)."""
    c1 = _c1(cfg, env_cfg)
    return Controller(cfg.name, TensorDictSequential(c1, TonicMixer(cfg.mixing.w1, cfg.mixing.w2, use_r2=False)),
                      {"c1": c1})


def build_vanilla(cfg: ControllerConfig, env_cfg: EnvConfig) -> Controller:
    actor, critic = make_vanilla(env_cfg.robot.n_links, cfg.hidden, cfg.layers)
    return Controller(cfg.name, actor, {"vanilla_actor": actor, "vanilla_critic": critic})


CONTROLLERS.register("contact_aware", ControllerSpec(
    build_contact_aware, (R2_PLAYER, C1_PLAYER), files={"c1": "c1.pt", "r2_actor": "r2.pt", "r2_critic": "r2.pt"},
    record_keys=C1_RECORD | {"r2/trigger": "event", "r2/tonic": "tonic_r2"}))
CONTROLLERS.register("ppoc_cpg", ControllerSpec(build_ppoc_cpg, (C1_PLAYER,), files={"c1": "c1.pt"},
                                                record_keys=C1_RECORD))
CONTROLLERS.register("vanilla_ppo", ControllerSpec(
    build_vanilla, (VANILLA_PLAYER,), actuation="direct",
    files={"vanilla_actor": "vanilla.pt", "vanilla_critic": "vanilla.pt"}))


PAPER_CONTROLLERS = ("contact_aware", "ppoc_cpg", "vanilla_ppo")  # their YAMLs share one set of settings


def as_controller(cfg: ControllerConfig, name: str) -> ControllerConfig:
    """The settings of controller ``name`` for a run configured with ``cfg``: the paper's three share theirs (its
    stages build all three from one config); from a plugin's config, a paper controller gets its own YAML."""
    if cfg.name in PAPER_CONTROLLERS or name not in PAPER_CONTROLLERS:
        return replace(cfg, name=name, _target_=None)
    from snakerl import compose

    return compose([f"controller={name}"]).controller


__all__ = ["CONTROLLERS", "C1ArrivalValue", "Controller", "ControllerSpec", "Deterministic", "NeutralR2",
           "OptionCriticC1", "PAPER_CONTROLLERS", "Player", "TonicMixer", "as_controller", "build_controller", "hold_r2_neutral",
           "load_networks", "save_networks", "spec_of"]
