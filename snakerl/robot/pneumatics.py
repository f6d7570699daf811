"""Pneumatic chambers: the nonlinear, delayed, stochastic map from chamber command to bending torque.

Each link has two chambers; the sign of the command c in [-1, 1] picks the one that is pressurised, the
other vents. Pressure (in units of full pressure) follows its target with a first-order lag, carries
Gaussian noise, and is mapped to torque through a saturating tanh. None of this depends on the physics,
so a whole control window of torques is computed before MuJoCo steps.
"""

from __future__ import annotations

import math
import numpy as np
import torch

from snakerl.config import PneumaticsConfig


def lag_alpha(lag: float, dt: float) -> float:
    """The exact discretisation of the first-order lag over ``dt``."""
    return 1.0 - math.exp(-dt / lag)


class Pneumatics:
    """Chamber pressures [..., 2, n] (left/+ chamber, right/- chamber) and the torque they make.

    ``alpha`` and ``noise_std`` are the config's scalars, or arrays [N, 1, 1] and [N, 1, 1, 1] of one value per
    snake (set by snakerl.env.randomize), which broadcast over the pressures and the noise of N snakes."""

    def __init__(self, cfg: PneumaticsConfig, dt: float):
        self.cfg = cfg
        self.alpha = lag_alpha(cfg.lag, dt)
        self.noise_std = cfg.noise_std
        self.norm = math.tanh(cfg.saturation)

    def torque(self, pressure: torch.Tensor) -> torch.Tensor:
        s = self.cfg.saturation
        bend = torch.tanh(s * pressure) / self.norm
        return self.cfg.max_torque * (bend[..., 0, :] - bend[..., 1, :])

    def rollout(self, pressure: torch.Tensor, command: torch.Tensor, generator: torch.Generator | None = None
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """Advance pressures through commands [..., K, n]; returns (final pressure, torque [..., K, n])."""
        p, torque = self.rollout_numpy(pressure.detach().to(torch.float64).numpy(),
                                       command.detach().to(torch.float64).numpy(), generator)
        return torch.from_numpy(p).to(pressure.dtype), torch.from_numpy(torque).to(command.dtype)

    def rollout_numpy(self, pressure: np.ndarray, command: np.ndarray, generator: torch.Generator | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
        """``rollout`` on float64 numpy arrays, the env's hot path (numpy's per-operation cost is a fraction of
        torch's on a few dozen snakes). The noise is still drawn by torch from ``generator`` and tanh is still
        torch's, so the torques are bit for bit those of the all-torch version."""
        command = np.minimum(np.maximum(command, -1.0), 1.0)  # np.clip's wrapper costs more
        target = np.stack((np.maximum(command, 0.0), np.maximum(-command, 0.0)), axis=-2)  # [..., K, 2, n]
        noise = self.noise_std * torch.randn(target.shape, generator=generator, dtype=torch.float64).numpy()
        observed = np.empty_like(target)
        for k in range(target.shape[-3]):
            pressure = pressure + self.alpha * (target[..., k, :, :] - pressure)
            np.add(pressure, noise[..., k, :, :], out=observed[..., k, :, :])
        observed = np.minimum(np.maximum(observed, 0.0), 1.0)
        bend = torch.tanh(torch.from_numpy(self.cfg.saturation * observed)).numpy() / self.norm
        return pressure, self.cfg.max_torque * (bend[..., 0, :] - bend[..., 1, :])
