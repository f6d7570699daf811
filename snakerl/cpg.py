"""The Matsuoka CPG network of eq. (2), batched in torch (written by hand: no library has it).

Each of the n oscillators has an extensor (e) and a flexor (f) neuron with activation x, self-inhibition y
and output z = max(0, x). The neurons of one oscillator inhibit each other through ``a``; each neuron
inhibits itself through ``b``; oscillator i is inhibited by the same-type neuron of its neighbours through
w_ji (``w_head`` from oscillator i-1, ``w_tail`` from i+1). K_f multiplies both time constants, so the whole
trajectory is time-scaled by K_f: the period is proportional to K_f (not to sqrt(K_f) as the paper's text
suggests; ``tests/test_cpg.py`` measures it). The output is psi_i = z_i^e - z_i^f.
"""

from __future__ import annotations

from typing import Tuple

import torch

from snakerl.config import CPGConfig


@torch.jit.script
def _matsuoka_window(state: torch.Tensor, u_e: torch.Tensor, kf: torch.Tensor, coupling: torch.Tensor, a: float,
                     b: float, tau_r: float, tau_a: float, steps: int, dt: float) -> Tuple[torch.Tensor, torch.Tensor]:
    """Euler steps of eq. (2) with constant inputs (scripted: the step loop is the env's hot path)."""
    u = torch.stack((u_e, 1.0 - u_e), dim=-2)
    gain_r = dt / (kf.unsqueeze(-1) * tau_r)
    gain_a = dt / (kf.unsqueeze(-1) * tau_a)
    x, y = state[..., :2, :], state[..., 2:, :]
    psi = []
    for _ in range(steps):
        z = x.clamp(min=0.0)
        x, y = x + gain_r * (u - x - a * z.flip(-2) - b * y - y @ coupling), y + gain_a * (z - y)
        z = x.clamp(min=0.0)
        psi.append(z[..., 0, :] - z[..., 1, :])
    return torch.cat((x, y), dim=-2), torch.stack(psi, dim=-2)


class MatsuokaCPG(torch.nn.Module):
    """A chain of n Matsuoka oscillators; state is a tensor [..., 4, n] = (x^e, x^f, y^e, y^f)."""

    def __init__(self, cfg: CPGConfig, n: int, dtype: torch.dtype = torch.float64):
        super().__init__()
        self.cfg = cfg
        self.n = n
        coupling = torch.zeros(n, n, dtype=dtype)  # coupling[j, i] = w_ji
        idx = torch.arange(n - 1)
        coupling[idx, idx + 1] = cfg.w_head  # oscillator i+1 is inhibited by its head-side neighbour i
        coupling[idx + 1, idx] = cfg.w_tail  # oscillator i is inhibited by its tail-side neighbour i+1
        self.register_buffer("coupling", coupling)
        self.dtype = dtype

    def initial_state(self, batch: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """A small random start: the symmetric point x = y = 0 is an unstable equilibrium."""
        state = 0.1 * torch.rand(batch, 4, self.n, generator=generator, dtype=self.dtype)
        return state

    def rollout(self, state: torch.Tensor, u_e: torch.Tensor, kf: torch.Tensor, steps: int, dt: float
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """Integrate `steps` Euler steps of dt with constant inputs; returns (final state, psi [..., steps, n])."""
        c = self.cfg
        return _matsuoka_window(state, u_e, kf, self.coupling, c.a, c.b, c.tau_r, c.tau_a, steps, dt)
