"""Pneumatic chambers: the nonlinear, delayed, stochastic map from chamber command to bending torque.

Each link has two chambers; the sign of the command c in [-1, 1] picks the one that is pressurised, the
other vents. Pressure (in units of full pressure) follows its target with a first-order lag, carries
Gaussian noise, and is mapped to torque through a saturating tanh. None of this depends on the physics,
so a whole control window of torques is computed before MuJoCo steps.
"""

from __future__ import annotations

import math
from typing import Tuple

import torch

from snakerl.config import PneumaticsConfig


@torch.jit.script
def _lag_window(pressure: torch.Tensor, target: torch.Tensor, noise: torch.Tensor, alpha: float
                ) -> Tuple[torch.Tensor, torch.Tensor]:
    """First-order lag through targets [..., K, 2, n]; returns (final pressure, noisy pressures per step)."""
    out = []
    for k in range(target.shape[-3]):
        pressure = pressure + alpha * (target[..., k, :, :] - pressure)
        out.append(pressure + noise[..., k, :, :])
    return pressure, torch.stack(out, dim=-3)


class Pneumatics:
    """Chamber pressures [..., 2, n] (left/+ chamber, right/- chamber) and the torque they make."""

    def __init__(self, cfg: PneumaticsConfig, dt: float):
        self.cfg = cfg
        self.alpha = 1.0 - math.exp(-dt / cfg.lag)  # exact discretisation of the first-order lag
        self.norm = math.tanh(cfg.saturation)

    def torque(self, pressure: torch.Tensor) -> torch.Tensor:
        s = self.cfg.saturation
        bend = torch.tanh(s * pressure) / self.norm
        return self.cfg.max_torque * (bend[..., 0, :] - bend[..., 1, :])

    def rollout(self, pressure: torch.Tensor, command: torch.Tensor, generator: torch.Generator | None = None
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """Advance pressures through commands [..., K, n]; returns (final pressure, torque [..., K, n])."""
        command = command.clamp(-1.0, 1.0)
        target = torch.stack((command.clamp(min=0.0), (-command).clamp(min=0.0)), dim=-2)  # [..., K, 2, n]
        noise = self.cfg.noise_std * torch.randn(target.shape, generator=generator, dtype=target.dtype)
        pressure, observed = _lag_window(pressure, target, noise, self.alpha)
        return pressure, self.torque(observed.clamp(0.0, 1.0))
