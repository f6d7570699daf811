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


class SelectFeatures(nn.Module):
    """Applies ``net`` to the input features ``index`` only (the index is saved with the weights, so a file
    trained on other features does not load)."""

    def __init__(self, index: torch.Tensor, net: nn.Module):
        super().__init__()
        self.register_buffer("index", index.clone())
        self.net = net

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x.index_select(-1, self.index))


def scaled_mlp(scale: torch.Tensor, out_features: int, hidden: int, layers: int) -> nn.Module:
    return Scaled(scale, mlp(scale.numel(), out_features, hidden, layers))


class MirrorSymmetric(nn.Module):
    """f(x) = (net(x) + sign * net(M x)) / 2: with M the world's left-right reflection (M M = I), entries of
    ``sign`` -1 are odd under it (steering actions) and +1 even (values, noise scales). A policy built so
    can only steer by what breaks the symmetry (a contact on one side, a post on one side), never by a
    constant bias."""

    def __init__(self, net: nn.Module, mirror: torch.Tensor, sign: torch.Tensor):
        super().__init__()
        self.inner = net
        self.register_buffer("mirror", mirror.clone(), persistent=False)
        self.register_buffer("sign", sign.clone(), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return 0.5 * (self.inner(x) + self.sign * self.inner(x @ self.mirror.T))
