"""Network builders shared by the controllers.

A policy reads several named observations (``goal``, ``curvature``, ...) and concatenates them in a fixed
order, its ``in_keys``: torchrl's ``TensorDictModule`` passes one positional tensor per in_key, so
:class:`Scaled` and :class:`MultiInputSequential` take several inputs and concatenate them first. A network
built from one flat input has the same children and state-dict keys, so its saved weights load unchanged.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import torch
from torch import nn
from torchrl.modules import MLP


def mlp(in_features: int, out_features: int, hidden: int, layers: int) -> nn.Module:
    """``layers`` linear layers (``layers - 1`` hidden layers of ``hidden`` units, tanh), as in the paper."""
    return MLP(in_features=in_features, out_features=out_features, num_cells=[hidden] * (layers - 1),
               activation_class=nn.Tanh)


def concat(xs: Sequence[torch.Tensor]) -> torch.Tensor:
    """The inputs side by side along the last dim (float32: the option index and flags are features too)."""
    return xs[0] if len(xs) == 1 else torch.cat([x.to(torch.float32) for x in xs], -1)


def input_scale(keys: Sequence[str], layout: Mapping[str, Sequence[float]]) -> torch.Tensor:
    """The per-entry scale of the concatenation of ``keys``, from a {key: per-entry magnitudes} layout."""
    return torch.tensor([v for key in keys for v in layout[key]], dtype=torch.float32)


def input_offset(keys: Sequence[str], layout: Mapping[str, Sequence[float]], key: str) -> int:
    """Where ``key``'s first entry sits in the concatenation of ``keys``."""
    return sum(len(layout[k]) for k in keys[: list(keys).index(key)])


class Scaled(nn.Module):
    """Concatenates its inputs, divides them by a fixed per-feature scale, then applies ``net``."""

    def __init__(self, scale: torch.Tensor, net: nn.Module):
        super().__init__()
        self.register_buffer("scale", scale.clone())
        self.net = net

    def forward(self, *xs: torch.Tensor) -> torch.Tensor:
        return self.net(concat(xs) / self.scale)


class MultiInputSequential(nn.Sequential):
    """``nn.Sequential`` whose first child takes all the inputs (one per in_key); the same children and
    state-dict keys as the ``nn.Sequential`` of the same modules."""

    def forward(self, *xs: torch.Tensor):
        first, *rest = list(self)
        out = first(*xs)
        for module in rest:
            out = module(out)
        return out


def scaled_mlp(scale: torch.Tensor, out_features: int, hidden: int, layers: int) -> nn.Module:
    return Scaled(scale, mlp(scale.numel(), out_features, hidden, layers))
