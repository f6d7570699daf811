"""The PPOC loss (Klissarov et al. 2017) for C1, written by hand: torchrl has no option-critic loss.

Terms, each returned under a ``loss_*`` key like torchrl's losses:
- ``loss_objective``: PPO's clipped surrogate on the intra-option policy pi_o(a | s) with GAE advantages
  (GAE bootstraps from U(s, o_prev), C1's value on arrival);
- ``loss_option``: the clipped surrogate on the policy over options pi_Omega(o | s), on the steps where an
  option was (re)chosen, with the same advantages;
- ``loss_termination``: the termination gradient beta(s, o_prev) (A_Omega(s, o_prev) + deliberation cost),
  A_Omega = Q(s, o_prev) - V(s), on the steps that had a previous option;
- ``loss_entropy``: minus the entropy bonuses of the intra-option Gaussian and of pi_Omega (pi_Omega's on every
  step);
- ``loss_critic``: the option-value critic Q(s, o) regressed on the GAE value targets of the option taken.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn

from snakerl.config import PPOConfig
from snakerl.controllers.c1 import OptionCriticC1, normal_entropy, normal_log_prob


def _clipped_surrogate(log_ratio: torch.Tensor, advantage: torch.Tensor, eps: float) -> torch.Tensor:
    ratio = log_ratio.exp()
    return -torch.min(ratio * advantage, ratio.clamp(1 - eps, 1 + eps) * advantage)


def _masked_mean(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    mask = mask.to(x.dtype)
    return (x * mask).sum() / mask.sum().clamp(min=1.0)


class PPOCLoss(nn.Module):
    out_keys = ["loss_objective", "loss_option", "loss_termination", "loss_entropy", "loss_critic", "entropy",
                "option_entropy"]  # as torchrl's losses name what forward returns

    def __init__(self, c1: OptionCriticC1, cfg: PPOConfig):
        super().__init__()
        self.c1 = c1
        self.cfg = cfg

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        cfg, c1 = self.cfg, self.c1
        means, term_logits, option_logits, prev = c1.heads(td)
        option = td.get("option")  # [B, 1]
        advantage = td.get("advantage").detach()
        mean = means.gather(-2, option.unsqueeze(-1).expand(*option.shape, c1.n)).squeeze(-2)
        std = c1.log_std[option.squeeze(-1)].exp()  # Normal(mean, std), without the distribution object
        log_prob = normal_log_prob(td.get("c1_action"), mean, std).sum(-1, keepdim=True)
        loss_objective = _clipped_surrogate(log_prob - td.get("c1_log_prob"), advantage, cfg.clip_epsilon).mean()

        log_pi_omega = option_logits.log_softmax(-1)
        switched = td.get("option_switched")
        option_ratio = log_pi_omega.gather(-1, option) - td.get("option_log_prob")
        loss_option = _masked_mean(_clipped_surrogate(option_ratio, advantage, cfg.clip_epsilon), switched)

        q = c1.q_values(td)
        valid = (prev >= 0).unsqueeze(-1)
        prev_c = prev.clamp(min=0).unsqueeze(-1)
        v = (log_pi_omega.exp() * q).sum(-1, keepdim=True)
        option_advantage = (q.gather(-1, prev_c) - v).detach() + cfg.deliberation_cost
        beta = term_logits.gather(-1, prev_c).sigmoid()
        loss_termination = _masked_mean(beta * option_advantage, valid)

        entropy = normal_entropy(std).sum(-1).mean()
        option_entropy = -(log_pi_omega.exp() * log_pi_omega).sum(-1, keepdim=True)
        option_entropy = option_entropy.mean()
        loss_entropy = -(cfg.entropy_coef * entropy + cfg.option_entropy_coef * option_entropy)

        q_taken = q.gather(-1, option)
        loss_critic = cfg.critic_coef * nn.functional.smooth_l1_loss(q_taken, td.get("value_target").detach())
        return TensorDict({"loss_objective": loss_objective, "loss_option": loss_option,
                           "loss_termination": loss_termination, "loss_entropy": loss_entropy,
                           "loss_critic": loss_critic, "entropy": entropy.detach(),
                           "option_entropy": option_entropy.detach()}, batch_size=[])
