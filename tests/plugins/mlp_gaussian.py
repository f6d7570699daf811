"""A controller defined outside snakerl: a plain MLP Gaussian policy from zeta to the CPG's tonic inputs and K_f,
trained by PPO. It is named only by ``_target_`` in ``conf/controller/mlp_gaussian.yaml`` (tests/test_extending.py:
on ``hydra.searchpath`` and with this folder on PYTHONPATH), and nothing under ``snakerl/`` names it."""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import NormalParamExtractor, ProbabilisticActor, TanhNormal, ValueOperator

from snakerl.controllers import Controller, ControllerSpec, Player
from snakerl.controllers.networks import mlp
from snakerl.env.snake_env import observation_size


def build(cfg, env_cfg) -> Controller:
    n, hidden = env_cfg.robot.n_links, int(cfg.params.get("hidden", 32))
    low = torch.tensor([0.0] * n + [env_cfg.cpg.kf_min])
    high = torch.tensor([1.0] * n + [env_cfg.cpg.kf_max])
    body = nn.Sequential(mlp(observation_size(n), 2 * (n + 1), hidden, 3), NormalParamExtractor())
    actor = ProbabilisticActor(TensorDictModule(body, in_keys=["observation"], out_keys=["loc", "scale"]),
                               in_keys=["loc", "scale"], out_keys=["action"], distribution_class=TanhNormal,
                               distribution_kwargs={"low": low, "high": high}, return_log_prob=True,
                               log_prob_key="action_log_prob")
    critic = ValueOperator(mlp(observation_size(n), 1, hidden, 3), in_keys=["observation"], out_keys=["state_value"])
    return Controller(cfg.name, actor, {"mlp_actor": actor, "mlp_critic": critic})


def spec() -> ControllerSpec:
    return ControllerSpec(build, (Player("mlp", "ppo", actor="mlp_actor", critic="mlp_critic"),),
                          record_keys={"mlp/tonic": "action"})
