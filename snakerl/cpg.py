"""The Matsuoka CPG network of eq. (2), batched in torch (written by hand: no library has it).

Each of the n oscillators has an extensor (e) and a flexor (f) neuron with activation x, self-inhibition y
and output z = max(0, x). The neurons of one oscillator inhibit each other through ``a``; each neuron
inhibits itself through ``b``; oscillator i is inhibited by the same-type neuron of its neighbours through
w_ji (``w_head`` from oscillator i-1, ``w_tail`` from i+1). K_f multiplies both time constants, so the whole
trajectory is time-scaled by K_f: the period is proportional to K_f (not to sqrt(K_f) as the paper's text
suggests; ``tests/test_cpg.py`` measures it). The output is psi_i = z_i^e - z_i^f.
"""

from __future__ import annotations

import numpy as np
import torch

from snakerl.config import CPGConfig


def matsuoka_window(state: np.ndarray, u_e: np.ndarray, kf: np.ndarray, coupling: torch.Tensor, a: float, b: float,
                    tau_r: float, tau_a: float, steps: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Euler steps of eq. (2) with constant inputs, in numpy: state [..., 4, n], u_e [..., n], kf [..., 1].

    The env's hot path: on a few dozen snakes, numpy's per-operation cost is a fraction of torch's (the
    TorchScript version of this loop took 0.6 ms per 32-snake window, this one about a third of that). The
    operations and their order are those of the torch version, and ``y @ coupling`` is still torch's product
    (after the first step one ``torch.mm`` on the rows of a contiguous buffer, what ``matmul`` folds such a batch
    into; numpy's summation order differs in the last bit), so the result is bit for bit the same
    (``tests/test_speed.py`` checks it against the torch version). Every update goes into preallocated buffers.
    """
    u = np.stack((u_e, 1.0 - u_e), axis=-2)
    kf = kf[..., None]
    gain_r = (1.0 / (kf * tau_r)) * dt  # torch evaluates ``dt / t`` as reciprocal(t) * dt
    gain_a = (1.0 / (kf * tau_a)) * dt
    n = u_e.shape[-1]
    x, y = state[..., :2, :].copy(), state[..., 2:, :].copy()  # C-contiguous copies, updated in place below
    inhibition = np.empty_like(y)
    y_rows, inhibition_rows = torch.from_numpy(y.reshape(-1, n)), torch.from_numpy(inhibition.reshape(-1, n))
    dx, term = np.empty_like(x), np.empty_like(x)
    psi = np.empty((*u_e.shape[:-1], steps, n))
    z = np.maximum(x, 0.0)
    for k in range(steps):  # the same operations in the same order as the torch version, into buffers
        if k == 0:  # on the state's strided view, as the torch version does (MKL's bits differ from the copy's)
            inhibition[...] = torch.from_numpy(state[..., 2:, :]).matmul(coupling).numpy()
        else:
            torch.mm(y_rows, coupling, out=inhibition_rows)
        np.subtract(u, x, out=dx)
        np.subtract(dx, np.multiply(a, z[..., ::-1, :], out=term), out=dx)
        np.subtract(dx, np.multiply(b, y, out=term), out=dx)
        np.subtract(dx, inhibition, out=dx)
        np.multiply(gain_r, dx, out=dx)
        np.multiply(gain_a, np.subtract(z, y, out=term), out=term)
        np.add(y, term, out=y)
        np.add(x, dx, out=x)
        np.maximum(x, 0.0, out=z)
        np.subtract(z[..., 0, :], z[..., 1, :], out=psi[..., k, :])
    return np.concatenate((x, y), axis=-2), psi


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
        """A small random start: the symmetric point x = y = 0 is an unstable equilibrium (on the generator's
        device)."""
        device = None if generator is None else generator.device
        return 0.1 * torch.rand(batch, 4, self.n, generator=generator, dtype=self.dtype, device=device)

    def rollout(self, state: torch.Tensor, u_e: torch.Tensor, kf: torch.Tensor, steps: int, dt: float
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """Integrate `steps` Euler steps of dt with constant inputs; returns (final state, psi [..., steps, n])."""
        c = self.cfg
        out, psi = matsuoka_window(state.detach().to(torch.float64).numpy(), u_e.detach().to(torch.float64).numpy(),
                                   kf.detach().to(torch.float64).numpy(), self.coupling.to(torch.float64),
                                   c.a, c.b, c.tau_r, c.tau_a, steps, dt)
        return torch.from_numpy(out).to(self.dtype), torch.from_numpy(psi).to(self.dtype)

    def rollout_numpy(self, state: np.ndarray, u_e: np.ndarray, kf: np.ndarray, steps: int, dt: float
                      ) -> tuple[np.ndarray, np.ndarray]:
        """``rollout`` on float64 numpy arrays (the env's path: no tensor conversions)."""
        c = self.cfg
        return matsuoka_window(state, u_e, kf, self.coupling, c.a, c.b, c.tau_r, c.tau_a, steps, dt)
