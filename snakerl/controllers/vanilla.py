"""Vanilla PPO baseline: an MLP from the state s (``goal`` and ``curvature``, in that order) straight to the n
chamber commands (no CPG)."""

from __future__ import annotations

from tensordict.nn import TensorDictModule
from torchrl.modules import NormalParamExtractor, ProbabilisticActor, TanhNormal, ValueOperator

from snakerl.env.snake_env import observation_layout
from snakerl.controllers.networks import MultiInputSequential, input_scale, scaled_mlp

VANILLA_IN_KEYS = ("goal", "curvature")


def make_vanilla(n_links: int, hidden: int, layers: int) -> tuple[ProbabilisticActor, ValueOperator]:
    """Actor over commands in [-1, 1] (TanhNormal) and a critic, both reading ``VANILLA_IN_KEYS`` (8 values for
    4 links)."""
    scale = input_scale(VANILLA_IN_KEYS, observation_layout(n_links))
    net = MultiInputSequential(scaled_mlp(scale, 2 * n_links, hidden, layers), NormalParamExtractor())
    module = TensorDictModule(net, in_keys=list(VANILLA_IN_KEYS), out_keys=["loc", "scale"])
    actor = ProbabilisticActor(module, in_keys=["loc", "scale"], out_keys=["action"], distribution_class=TanhNormal,
                               distribution_kwargs={"low": -1.0, "high": 1.0}, return_log_prob=True,
                               log_prob_key="action_log_prob")
    critic = ValueOperator(scaled_mlp(scale, 1, hidden, layers), in_keys=list(VANILLA_IN_KEYS),
                           out_keys=["state_value"])
    return actor, critic
