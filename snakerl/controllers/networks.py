"""Network builders shared by the controllers."""

from __future__ import annotations

import torch
from torch import nn
from torchrl.modules import MLP


def mlp(in_features: int, out_features: int, hidden: int, layers: int) -> nn.Module:
    """``layers`` linear layers (``layers - 1`` hidden layers of ``hidden`` units, tanh), as in the paper."""
    return MLP(in_features=in_features, out_features=out_features, num_cells=[hidden] * (layers - 1),
               activation_class=nn.Tanh)


class Scaled(nn.Module):
    """Divides the input by a fixed per-feature scale, then applies ``net``."""

    def __init__(self, scale: torch.Tensor, net: nn.Module):
        super().__init__()
        self.register_buffer("scale", scale.clone())
        self.net = net

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x / self.scale)


def scaled_mlp(scale: torch.Tensor, out_features: int, hidden: int, layers: int) -> nn.Module:
    return Scaled(scale, mlp(scale.numel(), out_features, hidden, layers))

