"""The linear tonic mixer of eq. (4): decodes raw actions with eq. (3) and composes the CPG action."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase


class TonicMixer(TensorDictModuleBase):
    """u1 = sigmoid(a1), u2 = sigmoid(a2); where ``event`` is set u = w1 u1 + w2 u2 (eq. 4), else u1;
    action = (u, K_f). With ``use_r2=False`` (C1 alone) u = u1 everywhere. Only C1 sets K_f."""

    out_keys = ["action", "tonic_c1", "tonic_r2", "tonic_mixed"]

    def __init__(self, w1: float, w2: float, use_r2: bool):
        super().__init__()
        self.w1, self.w2, self.use_r2 = float(w1), float(w2), use_r2
        self.in_keys = ["c1_action", "kf"] + (["r2_action", "event"] if use_r2 else [])

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        u1 = torch.sigmoid(td.get("c1_action"))
        if self.use_r2:
            u2 = torch.sigmoid(td.get("r2_action"))
            u = torch.where(td.get("event"), self.w1 * u1 + self.w2 * u2, u1)
        else:
            u2 = torch.zeros_like(u1)
            u = u1
        td.set("tonic_c1", u1)
        td.set("tonic_r2", u2)
        td.set("tonic_mixed", u)
        td.set("action", torch.cat((u, td.get("kf")), -1))
        return td
