"""Which CPG frequency each pneumatic lag needs, and which one a trained pair picks there.

    python experiments/diagnostics/kf_choice.py run_dir=results/robust_ft tests=50 seed=0 env.num_threads=1 out=DIR

Two tables for every lag of ``grid.lag`` (the robustness map's axis; the rest is the test scenario):

- ``gait``: the open-loop gait's speed for each of C1's K_f options (``controller.kf_options``) and a few between
  them, every tonic input at 0.5 (a straight wave), on the obstacle-free field: the head's net displacement from
  control step 30 to 150 over that time, mean of 4 snakes. It says what the action space can do in that world.
- ``choice``: the obstacle-aware pair of each run under ``run_dir`` on the same ``tests`` seeded test tasks,
  acting deterministically as in evaluation: the share of its running steps at each K_f option, its success rate and
  its centre-of-mass speed. A policy that cannot tell the lag apart keeps the nominal world's choice.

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
from snakerl.evaluation.runner import case_env, controller_policy, run_dirs, run_tests

ROW = "obstacle_aware_ppoc_cpg"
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
    """Share of the traced tests' running steps whose K_f is nearest each option."""
    kf = np.concatenate([step["kf"][:, 0] for step in trace])
    active = np.concatenate([step["active"] for step in trace])
    nearest = np.abs(kf[active, None] - np.asarray(options)[None]).argmin(axis=1)
    return [float((nearest == i).mean()) for i in range(len(options))]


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
        result["choice"][name] = {}
        for lag in cfg.grid.lag:
            env = case_env(ROW, with_lag(envs["test"], lag))
            record = run_tests(env, controller_policy(ROW, cfg, env, run), tests, cfg.budget.eval_max_steps,
                               cfg.seed, traces=tests)
            speed = record["com_path_m"].sum() / max(record["duration_s"].sum(), 1e-9)
            result["choice"][name][f"{lag:g}"] = {"kf_share": kf_shares(record["trace"], options),
                                                  "success_rate": float(record["success"].mean()),
                                                  "com_speed": float(speed)}
    lines = [f"K_f by pneumatic lag (experiments/diagnostics/kf_choice.py): open-loop straight gait speed (m/s), "
             f"{GAIT_SNAKES} snakes, steps {GAIT_FROM}-{GAIT_TO}, obstacle-free field", "",
             "| lag (s) | " + " | ".join(f"K_f {kf:g}" for kf in probes) + " |", "|---" * (len(probes) + 1) + "|"]
    for lag, speeds in result["gait"].items():
        best = max(speeds.values())
        lines.append(f"| {lag} | " + " | ".join(f"**{v:.3f}**" if v == best else f"{v:.3f}" for v in speeds.values())
                     + " |")
    lines += ["", f"{ROW} on {tests} test tasks, seed {cfg.seed}: share of running steps at each K_f option, success, "
              "centre-of-mass speed (m/s)", "",
              "| run | lag (s) | " + " | ".join(f"K_f {kf:g}" for kf in options) + " | success | speed |",
              "|---" * (len(options) + 4) + "|"]
    for name, lags in result["choice"].items():
        for lag, d in lags.items():
            lines.append(f"| {name} | {lag} | " + " | ".join(f"{s:.2f}" for s in d["kf_share"])
                         + f" | {d['success_rate']:.3f} | {d['com_speed']:.3f} |")
    write_report(out, "kf_choice", result, lines)


if __name__ == "__main__":
    main()
