"""R2: the event-triggered regulator, a Gaussian policy over n raw tonic actions a2 from zeta.

R2 reads zeta by name, in this order (``R2_IN_KEYS``, 26 entries for 4 links): C1's inputs (``goal``,
``curvature``, ``c1_prev_action``, ``c1_prev_option``, ``c1_prev_beta``; see snakerl.controllers.c1), then the
env's ``contact`` (tanh(f / contact_scale), 2(n + 1)) and ``nearest_obstacle`` (distance and bearing, 2).

R2 samples every step (cheap), but the mixer uses a2 only where the env's ``event`` flag is set, and R2's
policy loss counts only those steps (snakerl.training.learners).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from torch import nn
from torchrl.modules import IndependentNormal, NormalParamExtractor, ProbabilisticActor, ValueOperator

from snakerl.controllers.c1 import C1_IN_KEYS, INITIAL_MEAN_SCALE, c1_layout
from snakerl.controllers.networks import MultiInputSequential, concat, input_offset, input_scale, scaled_mlp

R2_IN_KEYS = (*C1_IN_KEYS, "contact", "nearest_obstacle")


def zeta_size(n_links: int) -> int:
    """The width of R2's input, all of zeta (26 for 4 links)."""
    return sum(len(c1_layout(n_links)[key]) for key in R2_IN_KEYS)


def zeta_entries(zeta: torch.Tensor, n_links: int) -> dict[str, torch.Tensor]:
    """A flat zeta [.., zeta_size] split into its named entries (``R2_IN_KEYS`` order): the inverse of the
    concatenation R2 makes, e.g. for zeta recorded before the entries had names."""
    layout = c1_layout(n_links)
    return dict(zip(R2_IN_KEYS, zeta.split([len(layout[key]) for key in R2_IN_KEYS], -1)))


def head_contact_index(n_links: int) -> int:
    """Where R2's input holds tanh(f1), the head's first contact entry (zeta_15 for 4 links)."""
    return input_offset(R2_IN_KEYS, c1_layout(n_links), "contact")


def make_r2(n_links: int, hidden: int, layers: int, init_std: float,
            reflex_gain: float | None = None) -> tuple[ProbabilisticActor, ValueOperator]:
    """Actor (a2 ~ N(loc(zeta), scale(zeta)), scale starting at ``init_std``) and critic, both reading
    ``R2_IN_KEYS`` (all of zeta).

    ``reflex_gain``: the head link's mean gets ``ContactReflex``'s learnable term k (-tanh f1), k starting there.
    """
    scale = input_scale(R2_IN_KEYS, c1_layout(n_links))
    body = scaled_mlp(scale, 2 * n_links, hidden, layers)
    critic_net = scaled_mlp(scale, 1, hidden, layers)
    with torch.no_grad():  # a2 starts near 0 (u2 = 0.5): a random R2 must not bias the gait by itself
        body.net[-1].weight[:n_links] *= INITIAL_MEAN_SCALE
        body.net[-1].bias[:n_links] = 0.0
    if reflex_gain is not None:
        body = ContactReflex(body, head_contact_index(n_links), reflex_gain)
    net = MultiInputSequential(body, NormalParamExtractor(scale_mapping=f"biased_softplus_{init_std}"))
    module = TensorDictModule(net, in_keys=list(R2_IN_KEYS), out_keys=["r2_loc", "r2_scale"])
    actor = ProbabilisticActor(module, in_keys={"loc": "r2_loc", "scale": "r2_scale"}, out_keys=["r2_action"],
                               distribution_class=IndependentNormal, return_log_prob=True,
                               log_prob_key="r2_log_prob")
    critic = ValueOperator(critic_net, in_keys=list(R2_IN_KEYS), out_keys=["r2_value"])
    return actor, critic


class ContactReflex(nn.Module):
    """Adds k (-tanh f1) to the head link's mean action (output 0 of ``net``), k a learned scalar starting at
    ``gain``: R2 starts from a fixed reaction to the head's contact (gain > 0: the paper's Fig. 11 direction)
    and PPO's gradient on k says whether the shared reward keeps, grows or drops it."""

    def __init__(self, net: nn.Module, contact_index: int, gain: float):
        super().__init__()
        self.net, self.contact_index = net, contact_index
        self.gain = nn.Parameter(torch.tensor(float(gain)))

    def forward(self, *xs: torch.Tensor) -> torch.Tensor:
        x = concat(xs)
        out = self.net(x)
        reflex = torch.zeros_like(out)
        reflex[..., 0] = -self.gain * x[..., self.contact_index]
        return out + reflex


class NeutralR2(TensorDictModuleBase):
    """R2 held at u2 = 0.5 (raw action 0) on every step: the ablation that keeps the mixer (its damping of C1 on
    triggered steps included) but removes whatever R2 learned."""

    in_keys = ["c1_action"]
    out_keys = ["r2_action"]

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        td.set("r2_action", torch.zeros_like(td.get("c1_action")))
        return td
