"""How much each of Table I's controllers touches the posts: the share of its running test steps with a contact on
the head (the jam rule's precondition) and anywhere on the body, and its head speed.

    python experiments/diagnostics/contact_exposure.py run_dir=results/paper tests=50 seed=8200 env.num_threads=1 out=DIR

A jam needs a head contact, so a controller whose head meets the posts more often can jam more whatever it does
at a contact. Each of the paper's three rows (obstacle-aware pair, obstacle-free C1, vanilla PPO) of every run
under ``run_dir`` meets the same ``tests`` seeded test tasks, acting deterministically as in evaluation; the
counts are over steps of tests still running. Writes ``contact_exposure.json``
and ``contact_exposure.md`` to ``out``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


from snakerl.cli import entry, output_dir, scenario_envs, write_report
from snakerl.config import ConfigError
from snakerl.evaluation.runner import PAPER_ROWS, ROWS, case_env, controller_policy, run_dirs, run_tests


def exposure(trace: list[dict], dt: float) -> dict:
    """Shares of the still-running steps of a ``run_tests`` trace with a head contact and with any contact (the
    head is the first body: the first two components of the contact vector f), and the mean head speed."""
    active = np.concatenate([step["active"] for step in trace])
    force = np.concatenate([np.abs(step["contact_force"]) for step in trace])
    moved = np.concatenate([np.linalg.norm(b["head_position"] - a["head_position"], axis=-1)  # steps 1 .. T-1
                            for a, b in zip(trace, trace[1:])]) if len(trace) > 1 else np.zeros(0)
    moving = np.concatenate([step["active"] for step in trace[1:]]) if len(trace) > 1 else np.zeros(0, bool)
    running = max(int(active.sum()), 1)
    return {"running_steps": int(active.sum()),
            "head_contact_share": float((force[:, :2].sum(axis=1) > 0)[active].sum() / running),
            "body_contact_share": float((force.sum(axis=1) > 0)[active].sum() / running),
            "head_speed": float(moved[moving].mean() / dt) if moving.any() else 0.0}


@entry
def main(cfg, raw):
    if not cfg.out:
        raise ConfigError("out=None is invalid: allowed a directory for the contact-exposure table")
    out = output_dir("out", cfg.out)
    run_dir = Path(cfg.run_dir or "")
    env_cfg = scenario_envs(cfg)["test"]
    tests = cfg.tests or 50
    result = {"tests": tests, "seed": cfg.seed, "runs": {}}
    for run in run_dirs(run_dir):
        name = str(run.relative_to(run_dir)) if run != run_dir else "."
        result["runs"][name] = {}
        for row in PAPER_ROWS:
            if not ROWS[row].trained(run):
                continue
            env = case_env(row, env_cfg)
            record = run_tests(env, controller_policy(row, cfg, env, run), tests, cfg.budget.eval_max_steps,
                               cfg.seed, traces=tests)
            result["runs"][name][row] = exposure(record["trace"], env.control_dt) | {
                "jam_ratio": float(record["jam_time_s"].sum() / max(record["duration_s"].sum(), 1e-9))}
    lines = [f"Contact exposure on {tests} test tasks, seed {cfg.seed} (experiments/contact_exposure.py): shares of the "
             "running steps", "", "| run | controller | running steps | head contact | any contact | head speed (m/s) | "
             "jam ratio |", "|---|---|---|---|---|---|---|"]
    for name, rows in result["runs"].items():
        for row, d in rows.items():
            lines.append(f"| {name} | {row} | {d['running_steps']} | {d['head_contact_share']:.3f} | "
                         f"{d['body_contact_share']:.3f} | {d['head_speed']:.3f} | {d['jam_ratio']:.3f} |")
    write_report(out, "contact_exposure", result, lines)


if __name__ == "__main__":
    main()
