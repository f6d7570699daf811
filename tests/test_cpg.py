"""The Matsuoka CPG (eq. 2): one limit cycle, a tonic bias that steers, K_f that sets the period, a travelling wave."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from snakerl.config import CPGConfig
from snakerl.cpg import MatsuokaCPG

DT = 0.01  # the env's physics rate


def run(n: int, state: torch.Tensor, u_e, kf, steps: int) -> np.ndarray:
    """psi [B, steps, n] for constant inputs, one value of u_e [B, n] and kf [B] per start state."""
    cpg = MatsuokaCPG(CPGConfig(), n)
    u_e = torch.as_tensor(u_e, dtype=torch.float64).expand(state.shape[0], n)
    kf = torch.as_tensor(kf, dtype=torch.float64).reshape(-1, 1).expand(state.shape[0], 1)
    return cpg.rollout(state, u_e, kf, steps, DT)[1].numpy()


def starts(n: int, batch: int, seed: int = 0) -> torch.Tensor:
    return MatsuokaCPG(CPGConfig(), n).initial_state(batch, torch.Generator().manual_seed(seed))


def upward_crossings(x: np.ndarray) -> np.ndarray:
    """Times (in steps, interpolated) at which x - mean(x) crosses zero upward."""
    y = x - x.mean()
    i = np.flatnonzero((y[:-1] < 0) & (y[1:] >= 0))
    return i + y[i] / (y[i] - y[i + 1])


def period(psi: np.ndarray) -> float:
    """Mean period (s) of the first oscillator of psi [steps, n]."""
    t = upward_crossings(psi[:, 0])
    assert len(t) >= 4, "not oscillating"
    return (t[-1] - t[0]) / (len(t) - 1) * DT


def cycle_mean(psi: np.ndarray) -> np.ndarray:
    """Mean of psi [steps, n] over whole periods, so the phase at the window's ends does not bias it."""
    t = upward_crossings(psi[:, 0]).astype(int)
    return psi[t[0]:t[-1]].mean(axis=0)


def test_same_limit_cycle_from_any_start():
    """Small random, large random, one-sided saturated and almost-symmetric starts settle on one cycle."""
    n = 4
    g = torch.Generator().manual_seed(1)
    saturated = torch.zeros(1, 4, n, dtype=torch.float64)
    saturated[:, 0], saturated[:, 1] = 10.0, -10.0
    adapted = torch.zeros(1, 4, n, dtype=torch.float64)
    adapted[:, 2] = 5.0  # extensor self-inhibition far above its equilibrium
    almost_symmetric = torch.zeros(1, 4, n, dtype=torch.float64)
    almost_symmetric[0, 0, 0] = 1e-6  # x = y = 0 is the unstable equilibrium
    state = torch.cat((starts(n, 3), 10 * (2 * torch.rand(3, 4, n, generator=g, dtype=torch.float64) - 1),
                       saturated, adapted, almost_symmetric))
    psi = run(n, state, 0.5, 0.25, 2000)[:, 1000:]
    amplitude = (psi.max(axis=1) - psi.min(axis=1)) / 2
    periods = np.array([period(p) for p in psi])
    assert (amplitude > 0.05).all()
    np.testing.assert_allclose(amplitude / amplitude[0], 1.0, rtol=0.01)
    np.testing.assert_allclose(periods / periods[0], 1.0, rtol=0.01)


@pytest.mark.parametrize("drive, low, high", [
    # u_e of one oscillator at a time, the others at 0.5: linear over the whole range tried
    ("single", 0.35, 0.65),
    # the same u_e on every oscillator (how the env turns): past |u_e - 0.5| = 0.1 the chain jumps to another
    # limit cycle on which the bias of links 1 and 3 falls back, so the linear range is narrower
    ("uniform", 0.40, 0.60),
])
def test_bias_grows_linearly_with_tonic_difference(drive, low, high):
    """The mean of psi_i is a line in u^e_i - u^f_i = 2 u^e_i - 1 with a positive slope (R^2 >= 0.95)."""
    n, levels = 4, np.linspace(low, high, 11)
    if drive == "single":
        u_e = np.full((n, len(levels), n), 0.5)
        for i in range(n):
            u_e[i, :, i] = levels
        u_e = u_e.reshape(-1, n)
    else:
        u_e = np.repeat(levels[:, None], n, axis=1)
    psi = run(n, starts(n, len(u_e)), u_e, 0.25, 2000)[:, 1000:]
    bias = np.array([cycle_mean(p) for p in psi])
    if drive == "single":
        bias = bias.reshape(n, len(levels), n)[np.arange(n), :, np.arange(n)].T  # psi_i where u_e_i varies
    x = 2 * levels - 1
    for i in range(n):
        slope, intercept = np.polyfit(x, bias[:, i], 1)
        r2 = 1 - np.var(bias[:, i] - (slope * x + intercept)) / np.var(bias[:, i])
        assert slope > 0, f"link {i}: slope {slope}"
        assert r2 >= 0.95, f"link {i}: R^2 {r2:.3f}"
        assert abs(bias[len(levels) // 2, i]) < 1e-3  # balanced input: no bias


def test_period_is_proportional_to_kf():
    """K_f scales both time constants, so period / K_f is constant (the paper's omega ~ 1/sqrt(K_f) is not)."""
    kf = np.array([0.25, 0.4, 0.5, 0.75, 1.0])
    psi = run(4, starts(4, len(kf)), 0.5, kf, 6000)[:, 3000:]
    periods = np.array([period(p) for p in psi])
    print("periods (s):", dict(zip(kf.tolist(), periods.round(3).tolist())))
    assert (np.diff(periods) > 0).all()
    per_kf = periods / kf
    assert per_kf.max() / per_kf.min() - 1 < 0.03  # Euler at dt = 0.01 bends the exact law by ~2 %
    per_sqrt = periods / np.sqrt(kf)
    assert per_sqrt.max() / per_sqrt.min() > 1.5


@pytest.mark.parametrize("n", [4, 8])
def test_head_to_tail_travelling_wave(n):
    """Oscillator i+1 lags oscillator i by 30-120 deg (the cross-correlation peak within one period)."""
    psi = run(n, starts(n, 1), 0.5, 0.5, 3000)[0, 1000:]
    psi = psi - psi.mean(axis=0)
    T = period(psi) / DT
    lags = np.arange(int(T))
    for i in range(n - 1):
        a, b = psi[:, i], psi[:, i + 1]
        corr = [np.dot(a[: len(a) - lag], b[lag:]) for lag in lags]
        lag_deg = lags[int(np.argmax(corr))] / T * 360
        assert 30 <= lag_deg <= 120, f"link {i + 2} lags link {i + 1} by {lag_deg:.0f} deg"
