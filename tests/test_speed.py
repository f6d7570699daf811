"""The env's and C1's fast paths give bit for bit what the plain torch code they replaced gives: the CPG window and
the pneumatics in numpy, C1's Normal/Categorical maths without distribution objects."""

from __future__ import annotations


import pytest
import torch

from snakerl.config import CPGConfig, PneumaticsConfig
from snakerl.cpg import MatsuokaCPG
from snakerl.controllers.c1 import categorical_sample, normal_entropy, normal_log_prob
from snakerl.robot.pneumatics import Pneumatics


def torch_matsuoka(state, u_e, kf, coupling, a, b, tau_r, tau_a, steps, dt):
    """The torch version of eq. (2)'s window the numpy one replaced (it was TorchScript'ed; same ops eagerly)."""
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


def test_cpg_window_matches_torch_bitwise():
    c = CPGConfig()
    cpg = MatsuokaCPG(c, 4)
    g = torch.Generator().manual_seed(0)
    for batch in (1, 8, 32):
        state = cpg.initial_state(batch, g)
        for _ in range(5):
            u_e = torch.rand(batch, 4, generator=g, dtype=torch.float64)
            kf = 0.25 + 0.75 * torch.rand(batch, 1, generator=g, dtype=torch.float64)
            ref_state, ref_psi = torch_matsuoka(state, u_e, kf, cpg.coupling, c.a, c.b, c.tau_r, c.tau_a, 10, 0.01)
            new_state, new_psi = cpg.rollout_numpy(state.numpy().copy(), u_e.numpy(), kf.numpy(), 10, 0.01)
            assert torch.equal(ref_state, torch.from_numpy(new_state))
            assert torch.equal(ref_psi, torch.from_numpy(new_psi))
            state = ref_state


def test_pneumatics_match_torch_bitwise():
    cfg = PneumaticsConfig()
    pn = Pneumatics(cfg, 0.01)
    g = torch.Generator().manual_seed(0)
    pressure = torch.zeros(16, 2, 4, dtype=torch.float64)
    for _ in range(5):
        command = 3 * torch.rand(16, 10, 4, generator=g, dtype=torch.float64) - 1.5
        command[0, 0] = 0.0
        # the torch version it replaced
        ref_gen = torch.Generator().manual_seed(7)
        c = command.clamp(-1.0, 1.0)
        target = torch.stack((c.clamp(min=0.0), (-c).clamp(min=0.0)), dim=-2)
        noise = cfg.noise_std * torch.randn(target.shape, generator=ref_gen, dtype=target.dtype)
        p, out = pressure, []
        for k in range(target.shape[-3]):
            p = p + pn.alpha * (target[..., k, :, :] - p)
            out.append(p + noise[..., k, :, :])
        ref_torque = pn.torque(torch.stack(out, dim=-3).clamp(0.0, 1.0))
        new_p, new_torque = pn.rollout_numpy(pressure.numpy(), command.numpy(), torch.Generator().manual_seed(7))
        assert torch.equal(p, torch.from_numpy(new_p))
        assert torch.equal(ref_torque, torch.from_numpy(new_torque))
        pressure = p


def test_c1_distribution_maths_match_torch_distributions_bitwise():
    g = torch.Generator().manual_seed(0)
    loc, scale = torch.randn(512, 4, generator=g), torch.rand(512, 4, generator=g) + 0.05
    value = loc + scale * torch.randn(512, 4, generator=g)
    dist = torch.distributions.Normal(loc, scale)
    assert torch.equal(normal_log_prob(value, loc, scale), dist.log_prob(value))
    assert torch.equal(normal_entropy(scale), dist.entropy())
    logits = 3 * torch.randn(512, 3, generator=g)
    torch.manual_seed(3)
    ref = torch.distributions.Categorical(logits=logits).sample()
    torch.manual_seed(3)
    assert torch.equal(categorical_sample(logits), ref)


def test_mujoco_timers_splits_the_physics_step():
    import json
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "experiments/bench/mujoco_timers.py", "--num-envs", "2", "--steps", "3"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["mj_steps"] == 2 * 3 * 10  # snakes x control steps x physics steps per control step
    timers = result["timers"]
    assert timers["step"]["share"] == 1.0 and 0 < timers["constraint"]["share"] < 1
    assert timers["forward"]["us_per_step"] <= timers["step"]["us_per_step"]


def test_step_breakdown_times_every_stage():
    import json
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "experiments/bench/step_breakdown.py", "--num-envs", "2", "--steps", "3",
                           "--draws", "20"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    ms = result["ms_per_step"]["2"]
    stages = ("physics", "window", "observe", "to_tensordict", "rest_of_step", "step_mdp", "envbase_wrapper")
    assert all(ms[k] > 0 for k in stages)
    assert sum(ms[k] for k in stages) == pytest.approx(ms["total"], abs=0.01)
    assert 0 < ms["physics_share"] < 1 and isinstance(result["coupling_product_bit_mismatches"], int)
    assert ms["host_part"] == pytest.approx(ms["total"] - ms["physics"] - ms["window"], abs=0.01)


def test_step_breakdown_without_physics_times_the_host_part_of_still_snakes():
    import json
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "experiments/bench/step_breakdown.py", "--no-physics", "--num-envs", "3",
                           "--steps", "3", "--draws", "0"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    ms = result["ms_per_step"]["3"]
    assert result["physics"] == "stub" and ms["physics"] > 0 and 0 < ms["host_part"] < ms["total"]
    assert ms["host_part"] == pytest.approx(ms["total"] - ms["physics"] - ms["window"], abs=0.01)
