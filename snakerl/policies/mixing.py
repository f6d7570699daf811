"""The linear tonic mixer of eq. (4): decodes raw actions with eq. (3) and composes the CPG action."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase


class TonicMixer(TensorDictModuleBase):
    """u1 = sigmoid(a1), u2 = sigmoid(a2); where ``event`` is set u = w1 u1 + w2 u2 (``linear``, eq. 4) or
    u = clip(u1 + w2 (u2 - 0.5), 0, 1) (``residual``), else u1; action = (u, K_f).

    The residual mode gives R2 the linear mode's authority (w2 per unit of u2) without pulling C1 towards 0.5, so
    R2 held at 0.5 is C1 alone. With ``use_r2=False`` (C1 alone) u = u1 everywhere. Only C1 sets K_f.
    """

    out_keys = ["action", "tonic_c1", "tonic_r2", "tonic_mixed"]

    def __init__(self, w1: float, w2: float, use_r2: bool, mode: str = "linear"):
        super().__init__()
        self.w1, self.w2, self.use_r2, self.mode = float(w1), float(w2), use_r2, mode
        self.in_keys = ["c1_action", "kf"] + (["r2_action", "event"] if use_r2 else [])

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        u1 = torch.sigmoid(td.get("c1_action"))
        if self.use_r2:
            u2 = torch.sigmoid(td.get("r2_action"))
            mixed = (self.w1 * u1 + self.w2 * u2 if self.mode == "linear"
                     else torch.clamp(u1 + self.w2 * (u2 - 0.5), 0.0, 1.0))
            u = torch.where(td.get("event"), mixed, u1)
        else:
            u2 = torch.zeros_like(u1)
            u = u1
        td.set("tonic_c1", u1)
        td.set("tonic_r2", u2)
        td.set("tonic_mixed", u)
        td.set("action", torch.cat((u, td.get("kf")), -1))
        return td
