"""Table I metrics from per-test records, their readings, paired differences and R2's reaction to contact.

The paper's columns are open to readings; the defaults (``DEFAULT_READINGS``, docs/evaluation.md "Metric readings") are:

- jam ratio = time jammed / task time, jammed as snakerl.env.task reads it;
- average linear velocity = the head's path length / task time (``head_path``): the head is what the task
  tracks, and its path is what the paper's own numbers imply (0.139 m/s x 36.1 s = 5.0 m of path per 2 m
  goal); ``com_path`` (the centre of mass's path) is reported beside it;
- time per goal = the mean duration of the successful tasks (``successes``); ``total_over_goals`` (all task
  time over the goals reached, failures included) is reported beside it.

Intervals are seeded bootstrap 95% intervals over tests; paired differences resample the same tasks of both
controllers together.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from snakerl.arenas import field_name
from snakerl.training.checkpoint import write_text_atomic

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
VELOCITY_READINGS = {"head_path": "head_path_m", "com_path": "com_path_m"}
TIME_READINGS = ("successes", "total_over_goals")
PER_TEST = ("success", "failure", "stalled", "duration_s", "jam_time_s", "head_path_m", "com_path_m", "reward")
REWARD_RATE = "reward_per_s"  # the shared reward per second of task: what both players maximise, not a Table I column
FAILURES = ((1, "starvation"), (2, "missed"), (3, "timeout"))
BOOTSTRAP = 2000
R2_CASES = ("f1_neg", "f1_pos", "no_contact")
R2_BINS = np.linspace(-0.5, 0.5, 41)  # histogram of u2 - 0.5 per case (Fig. 11)


def _metrics(rec: dict, idx: np.ndarray, velocity: str = "head_path", time_per_goal: str = "successes"
             ) -> dict[str, float]:
    duration = rec["duration_s"][idx].sum()
    success = rec["success"][idx]
    times = rec["duration_s"][idx][success]
    if time_per_goal == "successes":
        per_goal = float(times.mean()) if times.size else float("nan")
    else:
        per_goal = float(duration / success.sum()) if success.sum() else float("nan")
    row = {
        "jam_ratio": float(rec["jam_time_s"][idx].sum() / duration) if duration else float("nan"),
        "avg_linear_velocity": float(rec[VELOCITY_READINGS[velocity]][idx].sum() / duration) if duration
        else float("nan"),
        "success_rate": float(success.mean()),
        "avg_time_per_goal": per_goal,
    }
    if "reward" in rec:  # records made by run_tests; hand-made ones in tests may lack it
        row[REWARD_RATE] = float(rec["reward"][idx].sum() / duration) if duration else float("nan")
    return row


def nan_mean(values) -> float:
    """The mean of the values that are not nan; nan where none is (np.nanmean would warn "Mean of empty slice")."""
    values = np.asarray(values, dtype=float)
    return float(np.nanmean(values)) if not np.isnan(values).all() else float("nan")


def nan_std(values) -> float:
    """The standard deviation of the values that are not nan; nan where none is."""
    values = np.asarray(values, dtype=float)
    return float(np.nanstd(values)) if not np.isnan(values).all() else float("nan")


def interval95(values) -> list[float]:
    """The 2.5th and 97.5th percentiles of the values that are not nan (a bootstrap's 95% interval); nan where
    none is, as with no success in any resample the time per goal (np.nanpercentile would warn "All-NaN slice")."""
    values = np.asarray(values, dtype=float)
    if np.isnan(values).all():
        return [float("nan"), float("nan")]
    return [float(np.nanpercentile(values, 2.5)), float(np.nanpercentile(values, 97.5))]


def failure_counts(rec: dict) -> dict[str, int]:
    counts = {name: int((rec["failure"] == code).sum()) for code, name in FAILURES}
    counts["timeout_stalled"] = int(rec["stalled"].sum())
    return counts


def summarise(rec: dict, seed: int = 0) -> dict:
    """One controller's row: the default readings with 95% bootstrap intervals over tests, the failures, and
    the other readings (``readings``: per velocity reading, per time-per-goal reading)."""
    n = rec["success"].shape[0]
    point = _metrics(rec, np.arange(n))
    rng = np.random.default_rng(seed)
    samples = [_metrics(rec, rng.integers(0, n, n)) for _ in range(BOOTSTRAP)]
    ci = {k: interval95([s[k] for s in samples]) for k in METRICS}
    everything = np.arange(n)
    readings = {
        "velocity": {v: _metrics(rec, everything, velocity=v)["avg_linear_velocity"] for v in VELOCITY_READINGS},
        "time_per_goal": {t: _metrics(rec, everything, time_per_goal=t)["avg_time_per_goal"] for t in TIME_READINGS},
    }
    return point | {"tests": n, "ci95": ci, "failures": failure_counts(rec), "readings": readings}


def pool_tests(records: list[dict]) -> dict:
    """Several runs' per-test arrays (same tasks in every run's record of each controller) end to end."""
    return {k: np.concatenate([r[k] for r in records]) for k in PER_TEST if all(k in r for r in records)}


def paired_difference(a: dict, b: dict, seed: int = 0, keys: tuple[str, ...] = METRICS) -> dict:
    """Metrics ``keys`` of ``a`` minus those of ``b`` on the same tests, with a 95% paired bootstrap interval:
    each resample draws test indices once and uses them for both controllers."""
    n = a["success"].shape[0]
    if b["success"].shape[0] != n:
        raise ValueError(f"paired records differ in length: {n} vs {b['success'].shape[0]} tests")

    def diff(idx):
        ma, mb = _metrics(a, idx), _metrics(b, idx)
        return {k: ma[k] - mb[k] for k in keys}

    point = diff(np.arange(n))
    rng = np.random.default_rng(seed)
    samples = [diff(rng.integers(0, n, n)) for _ in range(BOOTSTRAP)]
    ci = {k: interval95([s[k] for s in samples]) for k in keys}
    return {k: float(v) for k, v in point.items()} | {"ci95": ci, "tests": n}


def r2_response(samples: np.ndarray) -> dict:
    """R2's head-link reaction to contact from rows (f1, u2, u) of triggered steps: the mean R2 tonic input u2
    and mixed input u, the step counts and a histogram of u2 - 0.5 for f1 < 0, f1 > 0 and no f1 contact."""
    f1, u2, u = samples[:, 0], samples[:, 1], samples[:, 2]
    cases = dict(zip(R2_CASES, (f1 < 0, f1 > 0, f1 == 0)))

    def mean(x, m):
        return float(x[m].mean()) if m.any() else None

    return {"head_u2": {c: mean(u2, m) for c, m in cases.items()},
            "head_u": {c: mean(u, m) for c, m in cases.items()},
            "steps": {c: int(m.sum()) for c, m in cases.items()},
            "u2_minus_half_histogram": {"bins": R2_BINS.tolist(),
                                        **{c: np.histogram(u2[m] - 0.5, R2_BINS)[0].tolist()
                                           for c, m in cases.items()}}}


def scenario_text(env_cfg) -> str:
    ob, goal = env_cfg.obstacles, env_cfg.goal
    field = f"{field_name(ob)} field" if ob.enabled else "no obstacles"
    return (f"{env_cfg.scenario} scenario: {field}, goal {goal.distance:g} m at {goal.angle_min_deg:g}-"
            f"{goal.angle_max_deg:g} deg, accepting radius {goal.accept_radii[goal.level]:g} m")


def _cell(value, ci=None) -> str:
    if value is None or (isinstance(value, float) and np.isnan(value)):
        return "-"
    return f"{value:.3f}" + (f" [{ci[0]:.3f}, {ci[1]:.3f}]" if ci else "")


def write_table(metrics: dict, path: Path, paper: bool) -> None:
    """Table I laid out as in the paper (ours with 95% intervals, the paper's beside them where ``paper``:
    only for the test scenario, which its table measures), then the paired differences, R2's reaction to
    contact and every controller under the other metric readings."""
    rows = metrics["controllers"]
    runs = len(metrics["runs"])
    lines = [f"Performance comparison: {metrics['tests']} tasks per controller ({metrics['scenario']}), seed "
             f"{metrics['seed']}" + (f", mean over {runs} runs" if runs > 1 else ""), ""]
    smoke = metrics.get("smoke_budget_runs")
    if smoke:
        which = "these controllers were" if runs == 1 else f"{len(smoke)} of the {runs} runs were"
        lines += [f"**Untrained controllers (smoke budget)**: {which} trained with `budget=smoke`, a few hundred env "
                  "steps per stage to test the pipeline, so these numbers say nothing about the method.", ""]
    lines += ["| Method | " + " | ".join(COLUMNS.values()) + " | Failures |", "|---" * (len(COLUMNS) + 2) + "|"]
    for name, m in rows.items():
        cells = [_cell(m[k], m["ci95"][k]) for k in METRICS]
        f = m["failures"]
        cells.append(f"{f['starvation']} / {f['missed']} / {f['timeout']} ({f['timeout_stalled']})")
        lines.append(f"| {name} (ours) | " + " | ".join(cells) + " |")
        if paper and name in PAPER_TABLE_I:
            lines.append(f"| {name} (paper) | " + " | ".join(f"{PAPER_TABLE_I[name][k]}" for k in METRICS) + " | |")
    d = metrics["default_readings"]
    lines += ["", f"Readings: velocity `{d['velocity']}`, time per goal `{d['time_per_goal']}` "
              "(docs/evaluation.md, Metric readings). Failures: starvation / missed / timeout at the step limit (in brackets "
              "the stalled timeouts: head moved less than v0 x 30 s net in its last 30 s), over all tests."]
    if metrics["paired"]:
        lines += ["", "Paired differences on the same tasks (95% paired bootstrap intervals):", "",
                  "| Difference | " + " | ".join(COLUMNS.values()) + " | tests |", "|---" * (len(COLUMNS) + 2) + "|"]
        for label, p in metrics["paired"].items():
            lines.append(f"| {label} | " + " | ".join(_cell(p[k], p["ci95"][k]) for k in METRICS)
                         + f" | {p['tests']} |")
        if metrics.get("versus"):
            lines += ["", f"`<row>_minus_versus`: the row minus the same row of `{metrics['versus']['run_dir']}` "
                      f"(runs {', '.join(metrics['versus']['runs'])}), on the same tasks."]
    r2 = metrics.get("r2_response")
    if r2:
        lines += ["", "R2's head-link tonic input on triggered steps (obstacle-aware controller):", "",
                  "| | f1 < 0 | f1 > 0 | no f1 contact |", "|---|---|---|---|"]
        for key, label in (("head_u2", "mean u2 (R2)"), ("head_u", "mean u (mixed)"), ("steps", "steps")):
            lines.append(f"| {label} | " + " | ".join(str(r2[key][c]) if key == "steps" else _cell(r2[key][c])
                                                      for c in R2_CASES) + " |")
    lines += ["", "Other readings (velocity by path; time per goal):", "",
              "| Method | velocity head / CoM | time per goal successes / total over goals |", "|---|---|---|"]
    for name, m in rows.items():
        v, t = m["readings"]["velocity"], m["readings"]["time_per_goal"]
        lines.append(f"| {name} | {_cell(v['head_path'])} / {_cell(v['com_path'])} | "
                     f"{_cell(t['successes'])} / {_cell(t['total_over_goals'])} |")
    write_text_atomic("\n".join(lines) + "\n", path)
