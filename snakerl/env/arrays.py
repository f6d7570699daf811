"""One implementation of the env's rules over numpy and torch: the array namespace of the arrays at hand.

The task rules, the reward and the contact vector are written once against the array API (``xp.where``,
``xp.atan2``, ``xp.linalg.vector_norm``, ...). numpy 2 implements those names itself, so the C engine's path
runs plain numpy, the same operations Table I's bits rest on; torch tensors get array_api_compat's torch
namespace, so a device's path (the warp backend, issue #27) runs the same lines where its physics runs, with no
copy to the host. Masked updates are written as ``xp.where`` over all rows: boolean indexing makes a GPU wait
for the host to learn how many rows it selects.
"""

from __future__ import annotations

import numpy as np


def namespace(x):
    """numpy for a numpy array (or a scalar), array_api_compat's torch namespace for a torch tensor."""
    if isinstance(x, np.ndarray) or np.isscalar(x):
        return np
    from array_api_compat import torch as xt  # the device path's extra (snakerl[warp]) brings it

    return xt


def rows_of(mask, x):
    """``mask`` [N] shaped to broadcast against ``x`` [N, ...] in ``xp.where``."""
    return mask.reshape(mask.shape + (1,) * (x.ndim - mask.ndim))


class TorchDraws:
    """The draws the rules take from numpy's Generator (``uniform``, ``choice``, ``standard_normal``), as float64
    torch tensors from a torch generator on ``device``: a device's own streams, not numpy's. ``host`` is the numpy
    generator host code draws from (an obstacle layout's placement, snakerl.arenas)."""

    def __init__(self, seed: int, device):
        import torch

        self.torch, self.device = torch, torch.device(device)
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        self.host = np.random.default_rng(seed)

    def standard_normal(self, shape):
        t = self.torch
        return t.randn(tuple(shape), generator=self.generator, device=self.device, dtype=t.float64)

    def uniform(self, low: float, high: float, size: int):
        t = self.torch
        return low + (high - low) * t.rand(size, generator=self.generator, device=self.device, dtype=t.float64)

    def choice(self, values, size: int):
        t = self.torch
        index = t.randint(len(values), (size,), generator=self.generator, device=self.device)
        return t.as_tensor(values, dtype=t.float64, device=self.device)[index]


def to_numpy(x) -> np.ndarray:
    """A host copy of an env array for host code (recordings, figures): numpy's, or a tensor's from any device."""
    return np.array(x.cpu() if hasattr(x, "cpu") else x)
