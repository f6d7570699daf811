"""A run says what it does: train.py logs its run directory and each stage's start and end (console and
train.log), evaluation logs each row and where it wrote, record.py shows its steps and where it wrote, the
progress bars show "-" for a success rate no task measured, a smoke-budget table says its controllers are
untrained, and nothing in the smoke pipeline warns about an all-NaN slice."""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np

from snakerl.evaluation.metrics import summarise, write_table
from snakerl.evaluation.plots import FIG8, FIG10, FIG11
from snakerl.evaluation.runner import mean_over_runs, smoke_trained

ROOT = Path(__file__).resolve().parent.parent
STAGES = ("pretrain", "vanilla", "fictitious_play", "single_player", "evaluate")


def _run(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)


def test_the_smoke_pipeline_says_what_it_does(smoke_pipeline):
    log = (smoke_pipeline / "hydra" / "train.log").read_text()
    printed = (smoke_pipeline / "hydra" / "stdout.txt").read_text()
    errors = (smoke_pipeline / "hydra" / "stderr.txt").read_text()
    assert f"run directory: {smoke_pipeline.resolve()}" in log
    for i, stage in enumerate(STAGES, 1):
        assert re.search(rf"stage {i} of 5: {stage} \(\w+ scenario\) starts", log), stage
        assert re.search(rf"stage {stage} ended after \d+ s: ", log), stage
    assert re.search(r"evaluating obstacle_aware_ppoc_cpg, row 1 of \d+: 2 tests of up to 100 steps", log)
    assert f"wrote {smoke_pipeline / 'metrics.json'} and {smoke_pipeline / 'table.md'}" in log
    assert all(f"wrote {smoke_pipeline / name}" in log for name in (FIG8, FIG10, FIG11))
    assert "run directory:" in printed  # Hydra sends the log to the console too
    assert "success=-" in errors and "success=nan" not in errors
    assert "RuntimeWarning" not in errors and "All-NaN" not in errors and "empty slice" not in errors
    table = (smoke_pipeline / "table.md").read_text()
    assert "**Untrained controllers (smoke budget)**" in table.splitlines()[2]
    assert json.loads((smoke_pipeline / "metrics.json").read_text())["smoke_budget_runs"] == ["."]


def test_evaluate_logs_each_row_and_where_it_wrote(smoke_pipeline, tmp_path):
    out = tmp_path / "eval"
    done = _run("experiments/evaluate.py", f"run_dir={smoke_pipeline}", f"out={out}", "tests=1",
                "budget.eval_max_steps=10", f"hydra.run.dir={tmp_path / 'hydra'}")
    assert done.returncode == 0, done.stderr[-2000:]
    log = (tmp_path / "hydra" / "evaluate.log").read_text()
    rows = re.findall(r"evaluating (\w+), row (\d+) of (\d+): 1 tests of up to 10 steps", log)
    assert [int(i) for _, i, _ in rows] == list(range(1, len(rows) + 1)) and len(rows) == int(rows[0][2]) >= 3
    assert f"wrote {out / 'metrics.json'} and {out / 'table.md'}" in log
    assert f"wrote {out / FIG8}" in log
    assert "RuntimeWarning" not in done.stderr


def test_record_shows_its_steps_and_where_it_wrote(tmp_path):
    out = tmp_path / "gait.rrd"
    done = _run("experiments/record.py", "env=free", f"out={out}", "steps=20", f"hydra.run.dir={tmp_path / 'hydra'}")
    assert done.returncode == 0, done.stderr[-2000:]
    assert re.search(r"recording: 100%.*\| 20/20", done.stderr)
    assert f"recording the open-loop gait (free scenario) for 20 steps into {out}" in done.stdout
    assert f"wrote {out}" in done.stdout and done.stdout.strip().splitlines()[-1] == str(out)


def _record(success: bool) -> dict:
    n = 3
    return {"success": np.full(n, success), "failure": np.full(n, 0 if success else 3), "stalled": np.zeros(n, bool),
            "duration_s": np.full(n, 10.0), "jam_time_s": np.zeros(n), "head_path_m": np.ones(n),
            "com_path_m": np.ones(n)}


def test_no_success_gives_nan_intervals_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy's "All-NaN slice" / "Mean of empty slice" would raise here
        row = summarise(_record(False))
        pooled = mean_over_runs({"a": {"x": row}, "b": {"x": summarise(_record(False))}})
    assert math.isnan(row["avg_time_per_goal"]) and all(math.isnan(v) for v in row["ci95"]["avg_time_per_goal"])
    assert math.isnan(pooled["x"]["avg_time_per_goal"]) and pooled["x"]["success_rate"] == 0.0
    assert summarise(_record(True))["ci95"]["avg_time_per_goal"] == [10.0, 10.0]


def test_only_a_smoke_trained_run_gets_the_untrained_line(tmp_path):
    for name, budget in (("smoke", {"name": "smoke"}), ("paper", {"name": "paper"}), ("old", {})):
        (tmp_path / name).mkdir()
        (tmp_path / name / "run.json").write_text(json.dumps({"config": {"budget": budget}, "resumes": []}))
    assert [smoke_trained(tmp_path / n) for n in ("smoke", "paper", "old", "none")] == [True, False, False, False]
    metrics = {"controllers": {"x": summarise(_record(True))}, "runs": ["."], "tests": 3, "seed": 0,
               "scenario": "test scenario", "default_readings": {"velocity": "head_path", "time_per_goal": "successes"},
               "paired": {}, "r2_response": None}
    write_table(metrics, tmp_path / "paper.md", paper=True)
    write_table(metrics | {"smoke_budget_runs": ["."]}, tmp_path / "smoke.md", paper=True)
    paper, smoke = (tmp_path / "paper.md").read_text(), (tmp_path / "smoke.md").read_text()
    assert "smoke" not in paper
    assert smoke.replace(smoke.splitlines()[2] + "\n\n", "", 1) == paper
