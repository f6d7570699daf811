"""C1: the option-critic controller of PPOC-CPG (Klissarov et al. 2017 over the Matsuoka CPG).

Written by hand because torchrl has no option-critic module. C1 reads, in this order (zeta_1:14 for 4 links):

======================  =====  ==================================================================================
key                     width  value
======================  =====  ==================================================================================
``goal``                4      the env's rho_g, d(rho_g)/dt, theta_g, d(theta_g)/dt
``curvature``           n      the env's kappa_1..n
``c1_prev_action``      n      C1's previous raw tonic actions a1 (0 at a reset)
``c1_prev_option``      1      its previous option index as a float32 feature (-1 at a reset: "none yet")
``c1_prev_beta``        1      its previous termination probability (0 at a reset)
======================  =====  ==================================================================================

Each of its K options is bound to one K_f; an intra-option Gaussian head per option gives the n raw tonic
actions a1 (u1 = sigmoid(a1) in the mixer), a termination head beta(s, o) per option decides whether the
previous option ends, and a policy over options pi_Omega(o | s) picks the next one. The current option persists
across steps as policy state, torchrl's way (as ``LSTMModule`` keeps its hidden state): C1 writes its outputs
under ``("next", "c1_prev_action")`` etc., ``step_mdp`` moves them to the next step's root, and the
:class:`~torchrl.envs.TensorDictPrimer` of :meth:`OptionCriticC1.make_tensordict_primer` (added to the env by
``snakerl.make_env(..., policy=...)``) sets the reset values at a reset. Where the env's ``is_init`` is set (a
reset, or the step after the env reset a diverged snake) C1 uses the reset memory whatever it reads, and the
primer writes it into the step's ``next`` too, so the value GAE bootstraps from sees it.
"""

from __future__ import annotations

import logging
import math

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import nn
from torchrl.data import Composite, Unbounded
from torchrl.envs import TensorDictPrimer
from torchrl.envs.utils import ExplorationType, exploration_type

from snakerl.env.snake_env import observation_layout
from snakerl.controllers.networks import input_scale, scaled_mlp


log = logging.getLogger(__name__)
TERMINATION_BIAS = -2.0
INITIAL_MEAN_SCALE = 0.01
C1_MEMORY_KEYS = ("c1_prev_action", "c1_prev_option", "c1_prev_beta")
C1_IN_KEYS = ("goal", "curvature", *C1_MEMORY_KEYS)  # the order C1's networks read them in
RESET_MEMORY = {"c1_prev_action": 0.0, "c1_prev_option": -1.0, "c1_prev_beta": 0.0}


def memory_layout(n_links: int) -> dict[str, list[float]]:
    """C1's memory entries and their typical magnitudes (the scale its networks divide by)."""
    return {"c1_prev_action": [2.0] * n_links, "c1_prev_option": [2.0], "c1_prev_beta": [1.0]}


def c1_layout(n_links: int) -> dict[str, list[float]]:
    """Every entry C1 or R2 reads: the env's observations and C1's memory."""
    return observation_layout(n_links) | memory_layout(n_links)


def c1_input_size(n_links: int) -> int:
    return sum(len(c1_layout(n_links)[key]) for key in C1_IN_KEYS)


class C1MemoryPrimer(TensorDictPrimer):
    """The primer of C1's memory: the reset values at a reset (TensorDictPrimer's own behaviour) and, on a step
    whose ``next`` has ``is_init`` set (the env reset a diverged snake), the reset values in ``next`` over what
    C1 wrote there."""

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        next_tensordict = super()._step(tensordict, next_tensordict)
        is_init = next_tensordict.get("is_init", None)
        if is_init is not None and is_init.any():
            for key in self.primers.keys(True, True):
                value = next_tensordict.get(key)
                reset = torch.full_like(value, float(self.default_value[key]))
                next_tensordict.set(key, torch.where(is_init, reset, value))
        return next_tensordict


def reset_memory(td: TensorDictBase) -> tuple[torch.Tensor, ...]:
    """C1's memory as read from ``td``, with the reset values where ``td`` has ``is_init`` set."""
    memory = tuple(td.get(key, None) for key in C1_MEMORY_KEYS)
    if any(value is None for value in memory):
        raise KeyError(f"C1 reads its memory {', '.join(C1_MEMORY_KEYS)}: build its env with "
                       "snakerl.make_env(..., policy=policy), which adds the primer that sets them")
    is_init = td.get("is_init", None)
    if is_init is None:
        return memory
    # no data-dependent shortcut (``if is_init.any()``): torch.export traces this for every step
    return tuple(torch.where(is_init, torch.full_like(value, RESET_MEMORY[key]), value)
                 for key, value in zip(C1_MEMORY_KEYS, memory))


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
    """Acts from ``C1_IN_KEYS``, then its ``extra_inputs`` ({env key: per-entry scale}, ``controller.c1_extra_inputs``),
    and ``is_init``; writes a1, the option, beta, their log-probs, K_f and its next memory (``("next",
    "c1_prev_action")`` etc.)."""

    out_keys = ["c1_action", "c1_log_prob", "option", "option_switched", "option_log_prob", "beta", "kf",
                *(("next", key) for key in C1_MEMORY_KEYS)]

    def __init__(self, n_links: int, kf_options: list[float], hidden: int, layers: int, init_log_std: float,
                 min_termination: float = 0.0, extra_inputs: dict[str, list[float]] | None = None):
        super().__init__()
        self.n = n_links
        self.extra_keys = list(extra_inputs or {})
        self.in_keys = [*C1_IN_KEYS, *self.extra_keys, "is_init"]
        # sampling only: the previous option ends with probability max(beta, min_termination), so every option
        # keeps being chosen now and then and its Q stays current (with beta -> 0 the untaken options' Q went
        # stale and C1 stayed on whichever K_f it held); beta itself, the loss and the deterministic rule are
        # unchanged
        self.min_termination = float(min_termination)
        self.k = self.n_options = len(kf_options)  # n_options: the trainer logs each option's usage
        scale = input_scale([*C1_IN_KEYS, *self.extra_keys], c1_layout(n_links) | dict(extra_inputs or {}))
        self.extra_width = scale.numel() - c1_input_size(n_links)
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
        self.register_load_state_dict_pre_hook(OptionCriticC1._widen_inputs)

    def _widen_inputs(self, state: dict, prefix: str, *_) -> None:
        """Weights of a C1 that read none of this one's extra inputs load with those inputs' weights at 0, so it acts as
        it did (to float32 rounding: the first layer sums more terms) and training can learn to use them (fictitious
        play from Table I's C1, say)."""
        narrow = c1_input_size(self.n)
        for name, net in (("actor", self.actor), ("critic", self.critic)):
            weight, scale = f"{prefix}{name}.net.0.weight", f"{prefix}{name}.scale"
            if self.extra_width and weight in state and state[weight].shape[1] == narrow:
                state[weight] = torch.cat((state[weight], state[weight].new_zeros(state[weight].shape[0],
                                                                                  self.extra_width)), 1)
                state[scale] = torch.cat((state[scale], net.scale[narrow:]))
                if name == "actor":
                    log.info("C1: weights without its extra inputs %s load with those at 0", self.extra_keys)

    def make_tensordict_primer(self) -> TensorDictPrimer:
        """The env transform that gives C1's memory its reset values (what ``get_primers_from_module`` finds)."""
        widths = {key: len(value) for key, value in memory_layout(self.n).items()}
        primers = Composite({key: Unbounded(shape=(widths[key],), dtype=torch.float32) for key in C1_MEMORY_KEYS})
        return C1MemoryPrimer(primers=primers, default_value=dict(RESET_MEMORY), expand_specs=True)

    def inputs(self, td: TensorDictBase) -> tuple[torch.Tensor, ...]:
        """C1's inputs in ``in_keys`` order (``is_init`` aside), its memory reset where ``is_init`` is set."""
        return (td.get("goal"), td.get("curvature"), *reset_memory(td), *(td.get(key) for key in self.extra_keys))

    def heads(self, td: TensorDictBase):
        """(means [.., K, n], termination logits [.., K], option logits [.., K], previous option [..])."""
        inputs = self.inputs(td)
        out = self.actor(*inputs)
        kn = self.k * self.n
        means = out[..., :kn].unflatten(-1, (self.k, self.n))
        prev = inputs[C1_IN_KEYS.index("c1_prev_option")][..., 0].round().long()
        return means, out[..., kn: kn + self.k], out[..., kn + self.k:], prev

    def q_values(self, td: TensorDictBase) -> torch.Tensor:
        return self.critic(*self.inputs(td))

    def arrival_value(self, td: TensorDictBase) -> torch.Tensor:
        """U(s, o_prev) = (1 - beta) Q(s, o_prev) + beta V(s), V = E_{pi_Omega} Q: the value GAE bootstraps."""
        _, term_logits, option_logits, prev = self.heads(td)
        q = self.q_values(td)
        v = (option_logits.softmax(-1) * q).sum(-1)
        valid = prev >= 0
        prev = prev.clamp(min=0).unsqueeze(-1)
        beta = term_logits.gather(-1, prev).squeeze(-1).sigmoid()
        u = (1 - beta) * q.gather(-1, prev).squeeze(-1) + beta * v
        return torch.where(valid, u, v).unsqueeze(-1)

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        means, term_logits, option_logits, prev = self.heads(td)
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
        td.set(("next", "c1_prev_action"), action.detach())
        td.set(("next", "c1_prev_option"), idx.float())
        td.set(("next", "c1_prev_beta"), beta.unsqueeze(-1).detach())
        return td


class C1ArrivalValue(TensorDictModuleBase):
    """The value module GAE calls for C1: writes U(s, o_prev) under ``c1_value``.

    It does not list ``is_init`` among its in_keys: torchrl's GAE ORs the root's ``is_init`` into ``next``'s for
    a value net that reads it (for recurrent nets), which would reset the memory C1 wrote for the step after
    every reset. It needs none: the primer has already put the reset memory wherever ``is_init`` is set."""

    out_keys = ["c1_value"]

    def __init__(self, c1: OptionCriticC1):
        super().__init__()
        self.c1 = c1
        self.in_keys = [key for key in c1.in_keys if key != "is_init"]

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        td.set("c1_value", self.c1.arrival_value(td))
        return td
