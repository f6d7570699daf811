"""C1: the option-critic controller of PPOC-CPG (Klissarov et al. 2017 over the Matsuoka CPG).

Written by hand because torchrl has no option-critic module. C1 sees zeta_1:14 (for n links: the 4 goal
values, n curvatures and its own previous outputs). Each of its K options is bound to one K_f; an
intra-option Gaussian head per option gives the n raw tonic actions a1 (u1 = sigmoid(a1) in the mixer), a
termination head beta(s, o) per option decides whether the previous option ends, and a policy over options
pi_Omega(o | s) picks the next one. The current option persists across steps without a recurrent state of
its own: the env echoes C1's outputs (``c1_feedback`` = a1, option, beta) into the next observation as
zeta_9:14, the paper's "previous option and terminating probability", so C1 reads its previous option from
the observation (-1 at a reset: choose afresh).
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import nn
from torchrl.envs.utils import ExplorationType, exploration_type

from snakerl.env.snake_env import observation_scale
from snakerl.controllers.networks import scaled_mlp


TERMINATION_BIAS = -2.0
INITIAL_MEAN_SCALE = 0.01


def c1_input_size(n_links: int) -> int:
    return 2 * n_links + 6


def is_deterministic() -> bool:
    return exploration_type() in (ExplorationType.DETERMINISTIC, ExplorationType.MODE, ExplorationType.MEAN)


_LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))


def normal_log_prob(value: torch.Tensor, loc: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """``torch.distributions.Normal(loc, scale).log_prob(value)``, the same operations in the same order (so the
    same bits), without building a distribution object and validating its arguments on every call."""
    return -((value - loc) ** 2) / (2 * scale**2) - scale.log() - _LOG_SQRT_2PI


def normal_entropy(scale: torch.Tensor) -> torch.Tensor:
    """``torch.distributions.Normal(loc, scale).entropy()``, as ``normal_log_prob``."""
    return 0.5 + 0.5 * math.log(2 * math.pi) + torch.log(scale)


def categorical_sample(logits: torch.Tensor) -> torch.Tensor:
    """``torch.distributions.Categorical(logits=logits).sample()``: the same normalisation and the same
    ``torch.multinomial`` draw (so the same random stream), without the distribution object."""
    probs = (logits - logits.logsumexp(dim=-1, keepdim=True)).softmax(-1)
    return torch.multinomial(probs.reshape(-1, logits.shape[-1]), 1, True).T.reshape(logits.shape[:-1])


class OptionCriticC1(TensorDictModuleBase):
    """Acts from ``observation``; writes a1, the option, beta, their log-probs, K_f and ``c1_feedback``."""

    in_keys = ["observation"]
    out_keys = ["c1_action", "c1_log_prob", "option", "option_switched", "option_log_prob", "beta", "kf",
                "c1_feedback"]

    def __init__(self, n_links: int, kf_options: list[float], hidden: int, layers: int, init_log_std: float,
                 min_termination: float = 0.0):
        super().__init__()
        self.n = n_links
        # sampling only: the previous option ends with probability max(beta, min_termination), so every option
        # keeps being chosen now and then and its Q stays current (with beta -> 0 the untaken options' Q went
        # stale and C1 stayed on whichever K_f it held); beta itself, the loss and the deterministic rule are
        # unchanged
        self.min_termination = float(min_termination)
        self.k = len(kf_options)
        self.obs_size = c1_input_size(n_links)
        self.prev_option_index = 4 + 2 * n_links  # zeta_13 for 4 links
        scale = observation_scale(n_links)[: self.obs_size]
        self.actor = scaled_mlp(scale, self.k * n_links + 2 * self.k, hidden, layers)
        self.log_std = nn.Parameter(torch.full((self.k, n_links), float(init_log_std)))
        self.critic = scaled_mlp(scale, self.k, hidden, layers)  # Q_Omega(s, o) for every option
        self.register_buffer("kf_values", torch.tensor(kf_options, dtype=torch.float32))
        with torch.no_grad():
            out = self.actor.net[-1]
            kn = self.k * n_links
            # tonic means start near 0 (u = 0.5, the balanced gait): random initial biases made every snake
            # circle, and the first thing PPO learned was to slow down rather than to steer
            out.weight[:kn] *= INITIAL_MEAN_SCALE
            out.bias[:kn] = 0.0
            # beta ~ 0.12 at the start: options last ~8 steps instead of switching at random
            out.bias[kn: kn + self.k] = TERMINATION_BIAS

    def heads(self, observation: torch.Tensor):
        """(means [.., K, n], termination logits [.., K], option logits [.., K], previous option [..])."""
        x = observation[..., : self.obs_size]
        out = self.actor(x)
        kn = self.k * self.n
        means = out[..., :kn].unflatten(-1, (self.k, self.n))
        prev = observation[..., self.prev_option_index].round().long()
        return means, out[..., kn: kn + self.k], out[..., kn + self.k:], prev

    def q_values(self, observation: torch.Tensor) -> torch.Tensor:
        return self.critic(observation[..., : self.obs_size])

    def arrival_value(self, observation: torch.Tensor) -> torch.Tensor:
        """U(s, o_prev) = (1 - beta) Q(s, o_prev) + beta V(s), V = E_{pi_Omega} Q: the value GAE bootstraps."""
        _, term_logits, option_logits, prev = self.heads(observation)
        q = self.q_values(observation)
        v = (option_logits.softmax(-1) * q).sum(-1)
        valid = prev >= 0
        prev = prev.clamp(min=0).unsqueeze(-1)
        beta = term_logits.gather(-1, prev).squeeze(-1).sigmoid()
        u = (1 - beta) * q.gather(-1, prev).squeeze(-1) + beta * v
        return torch.where(valid, u, v).unsqueeze(-1)

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        means, term_logits, option_logits, prev = self.heads(td.get("observation"))
        valid = prev >= 0
        prev_c = prev.clamp(min=0).unsqueeze(-1)
        beta = torch.where(valid, term_logits.gather(-1, prev_c).squeeze(-1).sigmoid(), torch.ones_like(prev,
                                                                                                     dtype=means.dtype))
        if is_deterministic():
            switch = beta > 0.5
            fresh = option_logits.argmax(-1)
        else:
            switch = torch.bernoulli(beta.clamp(min=self.min_termination)).bool()
            fresh = categorical_sample(option_logits)
        option = torch.where(switch, fresh, prev_c.squeeze(-1))
        idx = option.unsqueeze(-1)
        mean = means.gather(-2, idx.unsqueeze(-1).expand(*idx.shape, self.n)).squeeze(-2)
        std = self.log_std[option].exp()
        action = mean if is_deterministic() else mean + std * torch.randn_like(mean)
        log_prob = normal_log_prob(action, mean, std).sum(-1, keepdim=True)
        option_log_prob = option_logits.log_softmax(-1).gather(-1, idx)
        td.set("c1_action", action.detach())
        td.set("c1_log_prob", log_prob.detach())
        td.set("option", idx)
        td.set("option_switched", switch.unsqueeze(-1))
        td.set("option_log_prob", option_log_prob.detach())
        td.set("beta", beta.unsqueeze(-1).detach())
        td.set("kf", self.kf_values[option].unsqueeze(-1))
        td.set("c1_feedback", torch.cat((action, idx.float(), beta.unsqueeze(-1)), -1).detach())
        return td


class C1ArrivalValue(TensorDictModuleBase):
    """The value module GAE calls for C1: writes U(s, o_prev) under ``c1_value``."""

    in_keys = ["observation"]
    out_keys = ["c1_value"]

    def __init__(self, c1: OptionCriticC1):
        super().__init__()
        self.c1 = c1

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        td.set("c1_value", self.c1.arrival_value(td.get("observation")))
        return td
