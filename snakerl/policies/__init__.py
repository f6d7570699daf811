"""Controllers as TensorDict modules: C1 (option-critic), R2 (event-triggered), the tonic mixer, vanilla PPO.

``build_controller`` composes what the collector runs: ``TensorDictSequential(C1, R2, mixer)`` for
``contact_aware``, ``TensorDictSequential(C1, mixer)`` for ``ppoc_cpg`` and the vanilla actor for
``vanilla_ppo``. Each player's raw action and log-probability stay under its own keys (``c1_*``, ``r2_*``),
so either can learn while the other is frozen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type

from snakerl.config import ControllerConfig, EnvConfig
from snakerl.policies.c1 import C1ArrivalValue, OptionCriticC1
from snakerl.policies.mixing import TonicMixer
from snakerl.policies.r2 import NeutralR2, make_r2
from snakerl.policies.vanilla import make_vanilla


@dataclass
class Controller:
    name: str
    policy: TensorDictModuleBase
    networks: dict[str, nn.Module]  # everything with parameters, by the name checkpoints use

    def __getitem__(self, key: str) -> nn.Module:
        return self.networks[key]


def build_controller(cfg: ControllerConfig, env_cfg: EnvConfig) -> Controller:
    n = env_cfg.robot.n_links
    if cfg.name == "vanilla_ppo":
        actor, critic = make_vanilla(n, cfg.hidden, cfg.layers)
        return Controller(cfg.name, actor, {"vanilla_actor": actor, "vanilla_critic": critic})
    c1 = OptionCriticC1(n, list(cfg.kf_options), cfg.hidden, cfg.layers, cfg.init_log_std, cfg.c1_min_termination)
    networks: dict[str, nn.Module] = {"c1": c1}
    use_r2 = cfg.name == "contact_aware"
    mixer = TonicMixer(cfg.mixing.w1, cfg.mixing.w2, use_r2=use_r2, mode=cfg.mixing.mode)
    if use_r2:
        r2_log_std = cfg.init_log_std if cfg.r2_init_log_std is None else cfg.r2_init_log_std
        r2_actor, r2_critic = make_r2(n, cfg.hidden, cfg.layers, math.exp(r2_log_std), cfg.r2_mirror,
                                      cfg.r2_inputs, cfg.r2_reflex_gain)
        networks.update(r2_actor=r2_actor, r2_critic=r2_critic)
        policy = TensorDictSequential(c1, r2_actor, mixer)
    else:
        policy = TensorDictSequential(c1, mixer)
    return Controller(cfg.name, policy, networks)


class ActsDeterministically(TensorDictModuleBase):
    """A player that plays its deterministic action (mean tonic input; C1: its most likely option, switching
    when beta > 0.5) whatever exploration the collector asks for: a frozen player of a fictitious-play
    phase that ``algo.fp.frozen_player`` makes deterministic."""

    def __init__(self, module: TensorDictModuleBase):
        super().__init__()
        self.module = module
        self.in_keys, self.out_keys = module.in_keys, module.out_keys

    def forward(self, td):
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            return self.module(td)


def acting_policy(controller: Controller, learner: str | None, deterministic: frozenset[str]) -> TensorDictSequential:
    """The contact-aware policy of a fictitious-play phase in which ``learner`` ("C1", "R2" or None) learns:
    each other player named in ``deterministic`` acts deterministically, the rest sample."""
    if not deterministic - {learner}:
        return controller.policy
    c1, r2, mixer = controller.policy.module

    def acting(player: str, module):
        return ActsDeterministically(module) if player != learner and player in deterministic else module

    return TensorDictSequential(acting("C1", c1), acting("R2", r2), mixer)


def hold_r2_neutral(controller: Controller) -> TensorDictSequential:
    """The contact-aware policy with R2 replaced by :class:`NeutralR2` (the same C1 and mixer)."""
    if controller.name != "contact_aware":
        raise ValueError(f"hold_r2_neutral needs a contact_aware controller, got {controller.name}")
    c1, _, mixer = controller.policy.module
    return TensorDictSequential(c1, NeutralR2(), mixer)


__all__ = ["ActsDeterministically", "Controller", "acting_policy", "build_controller", "hold_r2_neutral", "NeutralR2",
           "C1ArrivalValue", "OptionCriticC1", "TonicMixer"]
