"""Table I metrics from per-test records, with seeded bootstrap 95% confidence intervals."""

from __future__ import annotations

from pathlib import Path

import numpy as np

PAPER_TABLE_I = {  # the paper's Table I, for comparison only
    "obstacle_aware_ppoc_cpg": {"jam_ratio": 0.165, "avg_linear_velocity": 0.139, "success_rate": 0.91,
                                "avg_time_per_goal": 36.1},
    "obstacle_free_ppoc_cpg": {"jam_ratio": 0.235, "avg_linear_velocity": 0.124, "success_rate": 0.82,
                               "avg_time_per_goal": 40.8},
    "vanilla_ppo": {"jam_ratio": 0.279, "avg_linear_velocity": 0.093, "success_rate": 0.74,
                    "avg_time_per_goal": 61.7},
}
COLUMNS = {"jam_ratio": "Jam ratio", "avg_linear_velocity": "Avg. linear velocity (m/s)",
           "success_rate": "Success rate", "avg_time_per_goal": "Avg. time per goal (s)"}  # Table I's columns
METRICS = tuple(COLUMNS)
BOOTSTRAP = 2000


def _metrics(rec: dict, idx: np.ndarray) -> dict[str, float]:
    duration = rec["duration_s"][idx].sum()
    success = rec["success"][idx]
    times = rec["duration_s"][idx][success]
    return {
        "jam_ratio": float(rec["jam_time_s"][idx].sum() / duration) if duration else float("nan"),
        "avg_linear_velocity": float(rec["distance_m"][idx].sum() / duration) if duration else float("nan"),
        "success_rate": float(success.mean()),
        "avg_time_per_goal": float(times.mean()) if times.size else float("nan"),
    }


def summarise(rec: dict, seed: int = 0) -> dict:
    """Jam ratio (jam time / task time), average speed (path length / task time), success rate and mean
    time of the successful tasks, each with a 95% bootstrap interval over tests."""
    n = rec["success"].shape[0]
    point = _metrics(rec, np.arange(n))
    rng = np.random.default_rng(seed)
    samples = [_metrics(rec, rng.integers(0, n, n)) for _ in range(BOOTSTRAP)]
    ci = {k: [float(np.nanpercentile([s[k] for s in samples], 2.5)),
              float(np.nanpercentile([s[k] for s in samples], 97.5))] for k in METRICS}
    failures = {name: int((rec["failure"] == code).sum()) for code, name in
                ((1, "starvation"), (2, "missed"), (3, "timeout"))}
    failures["timeout_stalled"] = int(rec["stalled"].sum())
    return point | {"tests": n, "ci95": ci, "failures": failures}


def scenario_text(env_cfg) -> str:
    ob, goal = env_cfg.obstacles, env_cfg.goal
    field = f"{ob.rows}x{ob.cols} field" if ob.enabled else "no obstacles"
    return (f"{env_cfg.scenario} scenario: {field}, goal {goal.distance:g} m at {goal.angle_min_deg:g}-"
            f"{goal.angle_max_deg:g} deg, accepting radius {goal.accept_radii[goal.level]:g} m")


def write_table(metrics: dict, path: Path, tests: int, seed: int, runs: int, scenario: str, paper: bool) -> None:
    """Table I laid out as in the paper, our numbers (with 95% intervals) beside the paper's (``paper``: only
    for the test scenario, which is what the paper's table measures)."""
    lines = [f"Performance comparison: {tests} tasks per controller ({scenario}), seed {seed}"
             + (f", mean over {runs} runs" if runs > 1 else ""), "",
             "| Method | " + " | ".join(COLUMNS.values()) + " | Failures |", "|---" * (len(COLUMNS) + 2) + "|"]
    for name, m in metrics.items():
        cells = [f"{m[k]:.3f} [{m['ci95'][k][0]:.3f}, {m['ci95'][k][1]:.3f}]" for k in METRICS]
        f = m["failures"]
        cells.append(f"{f['starvation']} / {f['missed']} / {f['timeout']} ({f['timeout_stalled']})")
        lines.append(f"| {name} (ours) | " + " | ".join(cells) + " |")
        if paper and name in PAPER_TABLE_I:
            lines.append(f"| {name} (paper) | " + " | ".join(f"{PAPER_TABLE_I[name][k]}" for k in METRICS) + " | |")
    lines += ["", "Failures: starvation / missed / timeout after the step limit (of which stalled: the head moved "
              "less than v0 x 30 s net in its last 30 s), over all tests."]
    path.write_text("\n".join(lines) + "\n")
