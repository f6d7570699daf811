"""R2: the event-triggered regulator, a Gaussian policy over n raw tonic actions a2 from zeta.

R2 samples every step (cheap), but the mixer uses a2 only where the env's ``event`` flag is set, and R2's
policy loss counts only those steps (snakerl.training.learners).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from torch import nn
from torchrl.modules import IndependentNormal, NormalParamExtractor, ProbabilisticActor, ValueOperator

from snakerl.env.snake_env import head_contact_index, observation_mirror, observation_scale, observation_size
from snakerl.policies.c1 import INITIAL_MEAN_SCALE
from snakerl.policies.networks import MirrorSymmetric, SelectFeatures, scaled_mlp


def make_r2(n_links: int, hidden: int, layers: int, init_std: float, mirror: bool = False, inputs: str = "all",
            reflex_gain: float | None = None) -> tuple[ProbabilisticActor, ValueOperator]:
    """Actor (a2 ~ N(loc(zeta), scale(zeta)), scale starting at ``init_std``) and critic, the critic reading all
    of zeta.

    ``inputs``: what the actor reads, all of zeta (the paper) or ``"contact"``: the contact forces and the nearest
    obstacle's distance and bearing only (zeta_15:26), so that it can steer by nothing but what triggered it.
    ``mirror``: both are made left-right symmetric (``MirrorSymmetric``): loc odd, scale and value even under the
    reflection of zeta, so what R2 learns from a contact on one side holds, reflected, for the other side.
    ``reflex_gain``: the head link's mean gets ``ContactReflex``'s learnable term k (-tanh f1), k starting there.
    """
    scale, size = observation_scale(n_links), observation_size(n_links)
    index = torch.arange(head_contact_index(n_links) if inputs == "contact" else 0, size)
    body = scaled_mlp(scale[index], 2 * n_links, hidden, layers)
    critic_net = scaled_mlp(scale, 1, hidden, layers)
    with torch.no_grad():  # a2 starts near 0 (u2 = 0.5): a random R2 must not bias the gait by itself
        body.net[-1].weight[:n_links] *= INITIAL_MEAN_SCALE
        body.net[-1].bias[:n_links] = 0.0
    if inputs == "contact":
        body = SelectFeatures(index, body)
    if mirror:
        reflection = observation_mirror(n_links)
        body = MirrorSymmetric(body, reflection, torch.cat((-torch.ones(n_links), torch.ones(n_links))))
        critic_net = MirrorSymmetric(critic_net, reflection, torch.ones(1))
    if reflex_gain is not None:
        body = ContactReflex(body, head_contact_index(n_links), reflex_gain)
    net = nn.Sequential(body, NormalParamExtractor(scale_mapping=f"biased_softplus_{init_std}"))
    module = TensorDictModule(net, in_keys=["observation"], out_keys=["r2_loc", "r2_scale"])
    actor = ProbabilisticActor(module, in_keys={"loc": "r2_loc", "scale": "r2_scale"}, out_keys=["r2_action"],
                               distribution_class=IndependentNormal, return_log_prob=True,
                               log_prob_key="r2_log_prob")
    critic = ValueOperator(critic_net, in_keys=["observation"], out_keys=["r2_value"])
    return actor, critic


class ContactReflex(nn.Module):
    """Adds k (-tanh f1) to the head link's mean action (output 0 of ``net``), k a learned scalar starting at
    ``gain``: R2 starts from a fixed reaction to the head's contact (gain > 0: the paper's Fig. 11 direction)
    and PPO's gradient on k says whether the shared reward keeps, grows or drops it."""

    def __init__(self, net: nn.Module, contact_index: int, gain: float):
        super().__init__()
        self.net, self.contact_index = net, contact_index
        self.gain = nn.Parameter(torch.tensor(float(gain)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.net(x)
        reflex = torch.zeros_like(out)
        reflex[..., 0] = -self.gain * x[..., self.contact_index]
        return out + reflex


class NeutralR2(TensorDictModuleBase):
    """R2 held at u2 = 0.5 (raw action 0) on every step: the ablation that keeps the mixer (the linear mixer's
    damping of C1 on triggered steps included; with the residual mixer this is C1 alone) but removes whatever R2
    learned."""

    in_keys = ["c1_action"]
    out_keys = ["r2_action"]

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        td.set("r2_action", torch.zeros_like(td.get("c1_action")))
        return td


class ReflexR2(TensorDictModuleBase):
    """A fixed reflex in R2's place, or added to a learned R2's action (``base``): the diagnostics that ask
    what a reaction to contact would buy (experiments/r2_headroom.py, experiments/r2_sign.py).

    a2 = base(zeta) + gain * signal on the first ``links`` links (base 0 without one). ``source`` "contact":
    signal = -tanh(f1) (the paper's Fig. 11: f1 < 0 raises the head's extensor input, so gain > 0 is the
    paper's direction); "bearing": signal = sin(bearing of the nearest post), every triggered step."""

    out_keys = ["r2_action"]

    def __init__(self, source: str, gain: float, links: int, base: TensorDictModuleBase | None = None):
        super().__init__()
        self.source, self.gain, self.links, self.base = source, gain, links, base
        self.in_keys = ["observation", "c1_action"] + ([k for k in base.in_keys if k != "observation"] if base else [])

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        obs = td.get("observation")
        f1 = obs[..., head_contact_index(td.get("c1_action").shape[-1])]
        signal = -f1 if self.source == "contact" else torch.sin(obs[..., -1])
        a2 = self.base(td).get("r2_action").clone() if self.base is not None else torch.zeros_like(td.get("c1_action"))
        a2[..., : self.links] += self.gain * signal.unsqueeze(-1)
        td.set("r2_action", a2)
        return td
