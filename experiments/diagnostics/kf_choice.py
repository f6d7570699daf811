"""Which CPG frequency each pneumatic lag needs, and which one a trained pair picks there.

    python experiments/diagnostics/kf_choice.py run_dir=results/robust_ft tests=50 seed=0 env.num_threads=1 out=DIR

Two tables for every lag of ``grid.lag`` (the robustness map's axis; the rest is the test scenario):

- ``gait``: the open-loop gait's speed for each of C1's K_f options (``controller.kf_options``) and a few between
  them, every tonic input at 0.5 (a straight wave), on the obstacle-free field: the head's net displacement from
  control step 30 to 150 over that time, mean of 4 snakes. It says what the action space can do in that world.
- ``choice``: the CPG rows (the obstacle-aware pair and the obstacle-free C1) of each run under ``run_dir`` on the
  same ``tests`` seeded test tasks, acting deterministically as in evaluation: the share of its running steps at
  each K_f option, its success rate and its centre-of-mass speed. A policy that cannot tell the lag apart keeps the
  nominal world's choice. The K_f values are those the networks were trained with (C1's ``kf_values`` buffer).

Writes ``kf_choice.json`` and ``kf_choice.md`` to ``out``.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from snakerl import make_env
from snakerl.cli import entry, run_and_out, scenario_envs, write_report
from snakerl.config import EnvConfig
from snakerl.evaluation.runner import ROWS, case_env, controller_policy, run_dirs, run_tests

CPG_ROWS = ("obstacle_aware_ppoc_cpg", "obstacle_free_ppoc_cpg")
GAIT_SNAKES, GAIT_FROM, GAIT_TO = 4, 30, 150  # control steps: the first 3 s let the wave build up


def with_lag(env_cfg: EnvConfig, lag: float) -> EnvConfig:
    robot = env_cfg.robot
    return replace(env_cfg, robot=replace(robot, pneumatics=replace(robot.pneumatics, lag=lag)))


def gait_speed(env_cfg: EnvConfig, kf: float, seed: int) -> float:
    """Mean net head speed (m/s) of a straight open-loop wave at ``kf``."""
    env = make_env(env_cfg, num_envs=GAIT_SNAKES, seed=seed)
    action = torch.full((GAIT_SNAKES, env.n + 1), 0.5)
    action[:, env.n] = kf
    td = env.reset()
    start = None
    for step in range(GAIT_TO):
        td["action"] = action
        td = env.step(td)["next"]
        if step == GAIT_FROM:
            start = td["head_position"].clone()
    elapsed = (GAIT_TO - 1 - GAIT_FROM) * env_cfg.control_dt
    return float((td["head_position"] - start).norm(dim=1).mean() / elapsed)


def kf_shares(trace: list[dict], options: list[float]) -> list[float]:
    """Share of the traced tests' running steps at each K_f option."""
    kf = np.concatenate([step["kf"][:, 0] for step in trace])
    active = np.concatenate([step["active"] for step in trace])
    return [float(np.isclose(kf[active], option, atol=1e-6).mean()) for option in options]


def trained_options(policy) -> list[float]:
    """The K_f options a loaded policy acts with (they travel with C1's networks)."""
    return next(m.kf_values.tolist() for m in policy.modules() if hasattr(m, "kf_values"))


@entry
def main(cfg, raw):
    run_dir, out = run_and_out(cfg, "K_f table", sweeps=True)
    envs = scenario_envs(cfg)
    tests = cfg.tests or 50
    options = sorted(cfg.controller.kf_options)
    probes = sorted({*options, *np.round(np.linspace(min(options), max(options), 7), 3).tolist()})
    result = {"tests": tests, "seed": cfg.seed, "kf_options": options, "gait": {}, "choice": {}}
    for lag in cfg.grid.lag:
        free = with_lag(envs["free"], lag)
        result["gait"][f"{lag:g}"] = {f"{kf:g}": gait_speed(free, kf, cfg.seed) for kf in probes}
    for run in run_dirs(run_dir):
        name = str(run.relative_to(run_dir)) if run != run_dir else "."
        for row in (r for r in CPG_ROWS if ROWS[r].trained(run)):
            result["choice"].setdefault(row, {})[name] = {}
            for lag in cfg.grid.lag:
                env = case_env(row, with_lag(envs["test"], lag))
                policy = controller_policy(row, cfg, env, run)
                record = run_tests(env, policy, tests, cfg.budget.eval_max_steps, cfg.seed, traces=tests)
                speed = record["com_path_m"].sum() / max(record["duration_s"].sum(), 1e-9)
                values = trained_options(policy)
                result["choice"][row][name][f"{lag:g}"] = {
                    "kf_options": values, "kf_share": kf_shares(record["trace"], values),
                    "success_rate": float(record["success"].mean()), "com_speed": float(speed)}
    lines = [f"K_f by pneumatic lag (experiments/diagnostics/kf_choice.py): open-loop straight gait speed (m/s), "
             f"{GAIT_SNAKES} snakes, steps {GAIT_FROM}-{GAIT_TO}, obstacle-free field", "",
             "| lag (s) | " + " | ".join(f"K_f {kf:g}" for kf in probes) + " |", "|---" * (len(probes) + 1) + "|"]
    for lag, speeds in result["gait"].items():
        best = max(speeds.values())
        lines.append(f"| {lag} | " + " | ".join(f"**{v:.3f}**" if v == best else f"{v:.3f}" for v in speeds.values())
                     + " |")
    for row, runs in result["choice"].items():
        lines += ["", f"{row} on {tests} test tasks, seed {cfg.seed}: share of running steps at each of its K_f options, "
                  "success, centre-of-mass speed (m/s)", "",
                  "| run | lag (s) | K_f options | shares | success | speed |", "|---|---|---|---|---|---|"]
        for name, lags in runs.items():
            for lag, d in lags.items():
                lines.append(f"| {name} | {lag} | {' / '.join(f'{v:g}' for v in d['kf_options'])} | "
                             f"{' / '.join(f'{s:.2f}' for s in d['kf_share'])} | {d['success_rate']:.3f} | "
                             f"{d['com_speed']:.3f} |")
    write_report(out, "kf_choice", result, lines)


if __name__ == "__main__":
    main()
