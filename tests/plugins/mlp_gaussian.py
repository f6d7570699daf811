"""A controller defined outside snakerl: a plain MLP Gaussian policy from the env's named observations (goal,
curvature, contact, nearest obstacle, concatenated in that order) to the CPG's tonic inputs and K_f,
trained by PPO. It is named only by ``_target_`` in ``conf/controller/mlp_gaussian.yaml`` (tests/test_extending.py:
on ``hydra.searchpath`` and with this folder on PYTHONPATH), and nothing under ``snakerl/`` names it."""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import NormalParamExtractor, ProbabilisticActor, TanhNormal, ValueOperator

from snakerl.controllers import Controller, ControllerSpec, Player
from snakerl.controllers.networks import MultiInputSequential, mlp
from snakerl.env.snake_env import OBSERVATION_KEYS, observation_layout


class Concat(nn.Module):
    """``net`` on its inputs side by side (one per in_key)."""

    def __init__(self, net: nn.Module):
        super().__init__()
        self.net = net

    def forward(self, *xs: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat(xs, -1))


def build(cfg, env_cfg) -> Controller:
    n, hidden = env_cfg.robot.n_links, int(cfg.params.get("hidden", 32))
    low = torch.tensor([0.0] * n + [env_cfg.cpg.kf_min])
    high = torch.tensor([1.0] * n + [env_cfg.cpg.kf_max])
    width = sum(len(v) for v in observation_layout(n).values())
    body = MultiInputSequential(Concat(mlp(width, 2 * (n + 1), hidden, 3)), NormalParamExtractor())
    actor = ProbabilisticActor(TensorDictModule(body, in_keys=list(OBSERVATION_KEYS), out_keys=["loc", "scale"]),
                               in_keys=["loc", "scale"], out_keys=["action"], distribution_class=TanhNormal,
                               distribution_kwargs={"low": low, "high": high}, return_log_prob=True,
                               log_prob_key="action_log_prob")
    critic = ValueOperator(Concat(mlp(width, 1, hidden, 3)), in_keys=list(OBSERVATION_KEYS), out_keys=["state_value"])
    return Controller(cfg.name, actor, {"mlp_actor": actor, "mlp_critic": critic})


def spec() -> ControllerSpec:
    return ControllerSpec(build, (Player("mlp", "ppo", actor="mlp_actor", critic="mlp_critic"),),
                          record_keys={"mlp/tonic": "action"})
