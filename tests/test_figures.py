"""The paper's figures, the sweep table and the trained-controller recording, on one smoke run.

One module-scoped smoke pipeline (every stage, budget=smoke, fictitious play made to run both rounds) feeds
``make_figures`` (Figs. 8, 10, 11), ``experiments/record.py run_dir=...`` (a verified .rrd with C1's option
and termination, R2's trigger and action and the mixed tonic input); ``experiments/aggregate.py`` folds a
synthetic two-seed sweep into mean and std.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
from hydra import compose, initialize_config_dir

from snakerl.config import to_object
from snakerl.evaluation.metrics import summarise
from snakerl.evaluation.plots import (FIG8, FIG10, FIG11, curve_end, make_figures, phase_spans, read_history,
                                      snapshot_dirs)

ROOT = Path(__file__).resolve().parent.parent
RERUN = str(Path(sys.executable).with_name("rerun"))
from conftest import SMOKE_PIPELINE as SMOKE  # noqa: E402


def _run(*args: str, timeout: int = 150) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run(args, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)


def _metrics(success: list[bool], jam: float) -> dict:
    n = len(success)
    rec = {"success": np.array(success), "failure": np.where(success, 0, 1), "stalled": np.zeros(n, dtype=bool),
           "duration_s": np.full(n, 10.0), "jam_time_s": np.full(n, 10.0 * jam), "head_path_m": np.full(n, 1.0),
           "com_path_m": np.full(n, 0.8)}
    return summarise(rec, seed=0)


def test_figures_table_and_recording(smoke_pipeline, tmp_path):
    # Figs. 8, 10, 11 from the run; the snapshots in phase order
    assert [p.name for p in snapshot_dirs(smoke_pipeline)] == ["evaluation", "R1", "C2"]
    assert [s[0] for s in phase_spans(read_history(smoke_pipeline / "fictitious_play"))] == ["evaluation", "R1", "C2"]
    with initialize_config_dir(version_base="1.3", config_dir=str(ROOT / "configs")):
        cfg = to_object(compose(config_name="config", overrides=["env=test", *SMOKE]))
    written = make_figures(smoke_pipeline, cfg, cfg.env)
    assert sorted(p.name for p in written) == sorted([FIG8, FIG10, FIG11])
    for p in written:
        assert p.parent == smoke_pipeline and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
    ends = json.loads((smoke_pipeline / FIG8).with_suffix(".json").read_text())
    assert ends["fictitious_play"]["window_env_steps"] == ends["single_player"]["window_env_steps"]
    assert np.isclose(ends["fictitious_play_minus_single_player"]["mean"],
                      ends["fictitious_play"]["mean"] - ends["single_player"]["mean"])
    single = read_history(smoke_pipeline / "single_player")
    first_phase = phase_spans(single)[0]
    assert first_phase[0] == "evaluation"
    expected = curve_end(single, first_phase[2], first_phase[2] - first_phase[1])
    read = ends["single_player_evaluation_phase"]
    assert read["window_env_steps"] == expected["window_env_steps"] == [first_phase[1], first_phase[2]]
    assert np.isclose(read["mean"], expected["mean"]) and read["batches"] == expected["batches"] >= 1

    # aggregate.py on a two-seed sweep: one job dir per seed with metrics.json and Hydra's config
    sweep = tmp_path / "sweep"
    for job, (seed, success, jam) in enumerate(((3, [True, False], 0.1), (5, [True, True], 0.3))):
        (sweep / str(job) / ".hydra").mkdir(parents=True)
        (sweep / str(job) / ".hydra" / "config.yaml").write_text(f"seed: {seed}\n")
        metrics = {"controllers": {"obstacle_aware_ppoc_cpg": _metrics(success, jam),
                                   "vanilla_ppo": _metrics([False, True], 0.5)}}
        (sweep / str(job) / "metrics.json").write_text(json.dumps(metrics))
    done = _run(sys.executable, "experiments/aggregate.py", f"sweep_dir={sweep}")
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((sweep / "aggregate.json").read_text())
    aware = summary["controllers"]["obstacle_aware_ppoc_cpg"]
    assert aware["jobs"] == 2 and aware["tests"] == 4
    assert np.isclose(aware["mean"]["success_rate"], 0.75) and np.isclose(aware["std"]["success_rate"], 0.25)
    assert np.isclose(aware["mean"]["jam_ratio"], 0.2) and np.isclose(aware["std"]["jam_ratio"], 0.1)
    assert [j["seed"] for j in summary["jobs"].values()] == [3, 5]
    table = (sweep / "aggregate.md").read_text()
    assert "0.750 +- 0.250" in table and "0.200 +- 0.100" in table and "(paper)" in table
    assert table in done.stdout
    assert (sweep / ".aggregate").is_dir()  # Hydra's own output stays inside the sweep

    # record.py with run_dir: the trained obstacle-aware controller, deterministic, test scenario
    out = tmp_path / "aware.rrd"
    done = _run(sys.executable, "experiments/record.py", f"run_dir={smoke_pipeline}", *SMOKE, "steps=20", f"out={out}",
                f"hydra.run.dir={tmp_path / 'hydra'}")
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.strip().splitlines()[-1] == str(out)
    verify = _run(RERUN, "rrd", "verify", str(out))
    assert verify.returncode == 0, verify.stderr
    printed = _run(RERUN, "rrd", "print", str(out))
    assert printed.returncode == 0, printed.stderr
    entities = set(re.findall(r" - (/\S*) - data columns", printed.stdout))
    expected = {"/c1/option", "/c1/termination", "/r2/trigger", "/r2/tonic/0", "/mixer/tonic/0", "/snake/body",
                "/obstacles", "/goal/accepting_circle", "/cpg/kf"}
    assert expected <= entities, sorted(entities)


def test_sensitivity_folds_every_setting(smoke_pipeline, tmp_path):
    """experiments/sensitivity.py evaluates the paper's three rows under every setting, each into its own
    directory, and folds them into one table."""
    from experiments.sensitivity import SETTINGS

    out = tmp_path / "sensitivity"
    done = _run(sys.executable, "experiments/sensitivity.py", f"run_dir={smoke_pipeline}", f"out={out}", *SMOKE,
                "tests=1", "budget.eval_max_steps=10", f"hydra.run.dir={tmp_path / 'hydra'}", timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    table = (out / "table.md").read_text()
    for name in SETTINGS:
        metrics = json.loads((out / name / "metrics.json").read_text())
        assert set(metrics["controllers"]) == {"obstacle_aware_ppoc_cpg", "obstacle_free_ppoc_cpg", "vanilla_ppo"}
        assert table.count(f"| {name} |") == 3
    speed = {name: json.loads((out / name / "metrics.json").read_text())["controllers"]["vanilla_ppo"]
             ["avg_linear_velocity"] for name in ("chosen", "lag_0.2s")}
    assert speed["chosen"] != speed["lag_0.2s"]  # the setting's overrides reach the env
    assert table in done.stdout


def test_stalled_timeouts_are_the_ones_that_went_nowhere():
    from snakerl.evaluation.runner import stalled

    t = np.arange(101, dtype=float)[:, None]
    swing = 0.3 * np.sin(2 * np.pi * t / 10)
    drifting = np.concatenate((swing, 0.03 * t), axis=1)  # swings and drifts 0.9 m in 30 steps
    parked = np.concatenate((swing, np.zeros_like(t)), axis=1)  # swings as far, goes nowhere
    positions = np.stack((drifting, parked, parked), axis=1)
    positions[41:, 2] = positions[40, 2]  # test 2 ended at step 40 (not a timeout)
    steps, timed_out = np.array([100, 100, 40]), np.array([True, True, False])
    assert stalled(positions, steps, timed_out, window=30, min_displacement=0.6).tolist() == [False, True, False]
    assert stalled(positions, steps, timed_out, window=30, min_displacement=1.0).tolist() == [True, True, False]


def test_phase_values_pairs_each_phase_with_the_one_before(smoke_pipeline, tmp_path):
    out = tmp_path / "values"
    done = _run(sys.executable, "experiments/diagnostics/phase_values.py", f"run_dir={smoke_pipeline}", f"out={out}", *SMOKE,
                "tests=2", "env.episode_steps=20", f"hydra.run.dir={tmp_path / 'hydra'}", timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    block = json.loads((out / "phase_values.json").read_text())["runs"]["."]
    phases = [p.name for p in snapshot_dirs(smoke_pipeline)]
    singles = [s for s in ("single_player", "single_player_damped") if (smoke_pipeline / s / "c1.pt").exists()]
    assert singles
    for mode in ("deterministic", "sampling"):
        values, differences = block[mode]["values"], block[mode]["differences"]
        assert list(values) == [*phases, *singles]
        expected = [f"{b} - {a}" for a, b in zip(phases, phases[1:])]
        expected += [f"{phases[-1]} - {s}" for s in singles]
        assert list(differences) == expected
        d = differences[expected[0]]["v_s0"]
        a, b = values[phases[1]]["v_s0"]["mean"], values[phases[0]]["v_s0"]["mean"]
        assert np.isclose(d["mean"], a - b) and d["ci95"][0] <= d["mean"] <= d["ci95"][1]
    assert (out / "phase_values.md").read_text().count("\n| ") == 2 * len(expected) + 1


def test_curve_end_reads_the_last_window_of_env_steps():
    history = [{"frames": 1000.0 * i, "episode_reward": float(i)} for i in range(1, 11)]
    history.append({"frames": 11000.0, "episode_reward": float("nan")})  # a batch that ended no episode
    end = curve_end(history, 10000.0, window=3000.0)
    assert end["batches"] == 3 and np.isclose(end["mean"], 9.0) and np.isclose(end["sem"], 1 / np.sqrt(3))
    assert end["window_env_steps"] == [7000.0, 10000.0]


def test_compare_runs_prints_one_row_per_run(tmp_path):
    diff = {"success_rate": 0.1, "ci95": {"success_rate": [0.05, 0.15]}}
    for name, success in (("a", 0.8), ("b", 0.9)):
        (tmp_path / name).mkdir()
        metrics = {"controllers": {"obstacle_aware_ppoc_cpg": {"success_rate": success, "avg_linear_velocity": 0.15,
                                                               "avg_time_per_goal": 20.0, "tests": 10}},
                   "paired": {"aware_minus_r2_neutral": diff},
                   "r2_response": {"head_u2": {"f1_neg": 0.6, "f1_pos": 0.45, "no_contact": 0.5}}}
        (tmp_path / name / "metrics.json").write_text(json.dumps(metrics))
    done = _run(sys.executable, "experiments/compare_runs.py", str(tmp_path / "a"), str(tmp_path / "b"))
    assert done.returncode == 0, done.stderr
    rows = [line for line in done.stdout.splitlines() if line.startswith("| `")]
    assert len(rows) == 2 and "| 0.900 |" in rows[1]
    assert "+0.100 [+0.050, +0.150] | - | - | 0.600 / 0.450 (+0.150) | 10 |" in rows[0]
    assert _run(sys.executable, "experiments/compare_runs.py", str(tmp_path / "none")).returncode == 2


def test_compare_runs_maps_compares_two_maps_cell_by_cell(tmp_path):
    def rate(value, low, high):
        return {"success_rate": value, "ci95": {"success_rate": [low, high]}}

    for name, rates in (("robust", (0.95, 0.92)), ("nominal", (0.94, 0.30))):
        cells = [{"lag": lag, "friction": 0.3, "controllers": {"obstacle_aware_ppoc_cpg": rate(r, r - 0.05, r + 0.05)},
                  "paired": {"aware_minus_free": rate(0.2, 0.1, 0.3), "aware_minus_vanilla": rate(0.0, -0.1, 0.1)}}
                 for lag, r in zip((0.08, 0.25), rates)]
        (tmp_path / name).mkdir()
        (tmp_path / name / "metrics.json").write_text(json.dumps({"cells": cells}))
    done = _run(sys.executable, "experiments/compare_runs.py", "--maps", str(tmp_path / "robust"),
                str(tmp_path / "nominal"))
    assert done.returncode == 0, done.stderr
    assert "| 0.25 | 0.3 | 0.920 [0.870, 0.970] | 0.300 [0.250, 0.350] | +0.620 | 0.200 [0.100, 0.300] | " \
           "+0.000 [-0.100, +0.100] |" in done.stdout
    assert "worst cell 0.920 (lag 0.25 s, friction 0.3); 2 of 2 cells at 0.90 or above" in done.stdout
    assert "worst cells, first minus second: +0.620" in done.stdout
    assert "aware_minus_free's interval above 0 in 2 of 2 cells" in done.stdout
    assert "aware_minus_vanilla's interval above 0 in 0 of 2 cells" in done.stdout
    assert _run(sys.executable, "experiments/compare_runs.py", "--maps", str(tmp_path / "robust")).returncode == 2


def test_compare_runs_pretrain_reads_where_each_seeds_pretraining_ended(tmp_path):
    stage = tmp_path / "run" / "seed3" / "pretrain"
    stage.mkdir(parents=True)
    rows = ["frames,episode_reward,speed,level,option_usage/0,option_usage/1,option_switch_rate"]
    rows += [f"{50_000 * i},{10.0 * i},0.2,{min(i // 2, 2)},0.25,0.75,0.02" for i in range(1, 9)]
    (stage / "curves.csv").write_text("\n".join(rows) + "\n")
    done = _run(sys.executable, "experiments/compare_runs.py", "--pretrain", str(tmp_path / "run"))
    assert done.returncode == 0, done.stderr
    # the last 100k env steps: the batches at 350k and 400k (rewards 70, 80); level 2 first at 200k
    assert f"| `{tmp_path / 'run' / 'seed3'}` | 75.0 +- 5.0 | 0.200 | 0.25 / 0.75 | 0.020 | 200,000 (level 2) |" \
        in done.stdout
    assert _run(sys.executable, "experiments/compare_runs.py", "--pretrain", str(tmp_path / "none")).returncode == 2


def test_compare_runs_training_reads_each_seeds_curve_ends_and_values(tmp_path):
    seed = tmp_path / "run" / "seed0"
    (seed / "fictitious_play").mkdir(parents=True)
    (tmp_path / "run" / "metrics.json").write_text("{}")
    end = {"mean": 250.0, "sem": 2.0, "batches": 25, "window_env_steps": [100.0, 200.0]}
    (seed / "fig8_fictitious_play.json").write_text(json.dumps(
        {"fictitious_play": end, "single_player": end | {"mean": 260.0},
         "fictitious_play_minus_single_player": {"mean": -10.0, "sem": 3.0}}))
    (seed / "fictitious_play" / "fictitious_play.json").write_text(json.dumps(
        {"V": [100.0, 120.5], "V_sem": [1.0, 2.0], "converged": False, "frames": 4096}))
    # batches at 50k (outside the last 100k env steps), 150k and 200k: 10 tasks at 0.9, 30 at 0.5 count
    (seed / "fictitious_play" / "curves.csv").write_text(
        "frames,success_rate,tasks_ended\n50000,0.0,99\n150000,0.9,10\n200000,0.5,30\n")
    done = _run(sys.executable, "experiments/compare_runs.py", "--training", str(tmp_path / "run"))
    assert done.returncode == 0, done.stderr
    assert "| seed0 (env steps 100-200) | 250.0 +- 2.0 | 260.0 +- 2.0 | -10.0 +- 3.0 | - |" in done.stdout
    assert "| seed0 | 0.400 (40 tasks) | - |" in done.stdout  # (1 + 15) failed of 40; no single player
    assert "- seed0: V = 100.0 +- 1.0, 120.5 +- 2.0; converged False, 4,096 env steps" in done.stdout
    (seed / "metrics.json").write_text("{}")  # one run on its own (a probe directory) reads the same
    alone = _run(sys.executable, "experiments/compare_runs.py", "--training", str(seed))
    assert alone.returncode == 0, alone.stderr
    assert "| seed0 (env steps 100-200) | 250.0 +- 2.0 | 260.0 +- 2.0 | -10.0 +- 3.0 | - |" in alone.stdout
    (seed / "fig8_fictitious_play.json").write_text(json.dumps({"fictitious_play": end}))  # no single player
    alone = _run(sys.executable, "experiments/compare_runs.py", "--training", str(seed))
    assert alone.returncode == 0, alone.stderr
    assert "| seed0 (env steps 100-200) | 250.0 +- 2.0 | - | - | - |" in alone.stdout


def test_compare_runs_seeds_prints_each_controllers_success_per_seed(tmp_path):
    seeds = {"seed0": {"success_rate": 0.9}, "seed1": {"success_rate": 0.7}}
    metrics = {"controllers": {"vanilla_ppo": {"seeds": seeds, "std_across_seeds": {"success_rate": 0.1}}},
               "r2_response_by_run": {"seed0": {"head_u2": {"f1_neg": 0.6, "f1_pos": 0.45}}}}
    (tmp_path / "metrics.json").write_text(json.dumps(metrics))
    done = _run(sys.executable, "experiments/compare_runs.py", "--seeds", str(tmp_path))
    assert done.returncode == 0, done.stderr
    assert "| Success rate per seed | seed 0 | seed 1 | std |" in done.stdout
    assert "| vanilla_ppo | 0.90 | 0.70 | 0.100 |" in done.stdout
    assert "| head u2 split, f1 < 0 minus f1 > 0 | +0.150 | - | |" in done.stdout  # seed 1 has no R2 response
    one = tmp_path / "probe"  # a single run's metrics.json has no per-seed rows: a short error, not a traceback
    one.mkdir()
    (one / "metrics.json").write_text(json.dumps({"controllers": {"vanilla_ppo": {"success_rate": 0.9}}}))
    refused = _run(sys.executable, "experiments/compare_runs.py", "--seeds", str(one))
    assert refused.returncode == 2 and "--seeds" in refused.stderr and "Traceback" not in refused.stderr


def test_compare_runs_spread_lists_every_training_seed_with_mean_and_standard_error(tmp_path):
    """Two runs on the same tasks, one without vanilla PPO: a row per seed, then the mean over the seeds, the
    standard error across them (ddof 1) and the range; a column a run lacks counts only the seeds that have it."""
    def controller(rates):
        return {"seeds": {f"seed{i}": {"success_rate": r} for i, r in enumerate(rates)}}
    for name, pair, neutral, vanilla in (("a", [0.9, 1.0], [0.8, 0.9], [0.7, 0.7]), ("b", [0.8], [0.8], None)):
        controllers = {"obstacle_aware_ppoc_cpg": controller(pair), "obstacle_aware_r2_neutral": controller(neutral),
                       "single_player_ppoc_cpg": controller(neutral), "obstacle_free_ppoc_cpg": controller(neutral)}
        if vanilla:
            controllers["vanilla_ppo"] = controller(vanilla)
        (tmp_path / name).mkdir()
        (tmp_path / name / "metrics.json").write_text(json.dumps({"controllers": controllers}))
    done = _run(sys.executable, "experiments/compare_runs.py", "--spread", str(tmp_path / "a"), str(tmp_path / "b"))
    assert done.returncode == 0, done.stderr
    assert f"| `{tmp_path / 'b'}` seed0 | 0.80 | 0.80 | 0.80 | 0.80 | - | +0.00 | +0.00 |" in done.stdout
    assert "| mean (2/3 seeds) | 0.900 | 0.833 | 0.833 | 0.833 | 0.700 | +0.067 | +0.067 |" in done.stdout
    pair, rest, lead = (np.std(v, ddof=1) / np.sqrt(3) for v in ([0.9, 1.0, 0.8], [0.8, 0.9, 0.8], [0.1, 0.1, 0.0]))
    assert (f"| standard error across seeds (2/3 seeds) | {pair:.3f} | {rest:.3f} | {rest:.3f} | {rest:.3f} | 0.000 | "
            f"{lead:.3f} | {lead:.3f} |") in done.stdout
    assert "| range (2/3 seeds) | 0.80 to 1.00 |" in done.stdout and "| +0.00 to +0.10 |" in done.stdout


def test_contact_exposure_counts_running_steps_only(smoke_pipeline, tmp_path):
    """Shares count only the still-running steps (a head contact is f's first two components); the head speed
    comes from consecutive positions; on the smoke run every paper row of the run gets a line."""
    from experiments.diagnostics.contact_exposure import exposure

    def step(active, force, x):
        return {"active": np.array(active), "contact_force": np.array(force, dtype=float),
                "head_position": np.array([[x, 0.0], [0.0, 0.0]])}
    head, body, none = [1.0] + [0.0] * 9, [0.0] * 4 + [2.0] + [0.0] * 5, [0.0] * 10
    trace = [step([True, True], [head, none], 0.0), step([True, False], [body, head], 0.1),
             step([True, False], [none, head], 0.3)]
    d = exposure(trace, dt=0.1)
    assert d["running_steps"] == 4 and d["head_contact_share"] == 0.25 and d["body_contact_share"] == 0.5
    assert np.isclose(d["head_speed"], 1.5)  # 0.1 and 0.2 m in two running steps of 0.1 s

    out = tmp_path / "exposure"
    done = _run(sys.executable, "experiments/diagnostics/contact_exposure.py", f"run_dir={smoke_pipeline}", f"out={out}", *SMOKE,
                "tests=2", "budget.eval_max_steps=20", f"hydra.run.dir={tmp_path / 'hydra'}", timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    rows = json.loads((out / "contact_exposure.json").read_text())["runs"]["."]
    assert set(rows) == {"obstacle_aware_ppoc_cpg", "obstacle_free_ppoc_cpg", "vanilla_ppo"}
    assert all(0 <= r["head_contact_share"] <= r["body_contact_share"] <= 1 for r in rows.values())


def test_reward_terms_splits_each_term_by_contact(smoke_pipeline, tmp_path):
    """The summary averages each term over all steps and over the contact steps alone; on the smoke run the
    script's terms add up to the reward with the configured weights (all 1)."""
    from experiments.diagnostics.reward_terms import summarise_terms

    steps = {"r_att": np.array([1.0, 3.0, -1.0]), "r_rep": np.array([0.0, -2.0, 0.0]),
             "r_goal": np.zeros(3), "reward": np.array([1.0, 1.0, -1.0])}
    summary = summarise_terms(steps, np.array([False, True, True]))
    assert summary["contact_share"] == 2 / 3 and summary["all"]["r_att"]["mean"] == 1.0
    assert summary["contact"]["r_rep"] == {"mean": -1.0, "mean_abs": 1.0}
    assert summary["contact"]["r_att"]["mean_abs"] == 2.0

    out = tmp_path / "terms"
    done = _run(sys.executable, "experiments/diagnostics/reward_terms.py", f"run_dir={smoke_pipeline}", f"out={out}", *SMOKE,
                "tests=2", "budget.eval_max_steps=20", f"hydra.run.dir={tmp_path / 'hydra'}", timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads((out / "reward_terms.json").read_text())
    assert result["steps"] == 40
    whole = result["all"]
    assert np.isclose(whole["r_att"]["mean"] + whole["r_rep"]["mean"] + whole["r_goal"]["mean"],
                      whole["reward"]["mean"], atol=1e-6)


def test_r2_features_reads_the_learned_reflex_gain(env_config):
    from experiments.diagnostics.r2_features import reflex_gain
    from snakerl.config import ControllerConfig
    from snakerl.controllers import build_controller

    with_reflex = build_controller(ControllerConfig(hidden=8, layers=2, r2_reflex_gain=0.75), env_config("train"))
    plain = build_controller(ControllerConfig(hidden=8, layers=2), env_config("train"))
    assert reflex_gain(with_reflex.policy) == 0.75 and reflex_gain(plain.policy) is None


def test_r2_features_finds_the_signal_u2_follows(smoke_pipeline, tmp_path):
    """On synthetic samples the fit gives the whole variance to the group u2 was made from; on the smoke run
    the script writes a row per link of every run it finds."""
    from experiments.diagnostics.r2_features import fit_run

    rng = np.random.default_rng(0)
    samples = {"bearing": np.sin(rng.uniform(-3, 3, (400, 1))), "contact": np.tanh(rng.normal(size=(400, 10))),
               "curvature": rng.normal(size=(400, 4))}
    samples["u2"] = np.concatenate((0.3 * samples["bearing"], 0.2 * samples["contact"][:, :1] + 0.05), axis=1)
    links = fit_run(samples)["links"]
    assert np.isclose(links["link1"]["r2_alone"]["bearing"], 1.0) and links["link1"]["r2_alone"]["contact"] < 0.05
    assert links["link2"]["r2_alone"]["contact"] > 0.99 and links["link2"]["r2_alone"]["curvature"] < 0.05
    assert np.isclose(links["link2"]["mean"], 0.05 + 0.2 * samples["contact"][:, 0].mean())

    out = tmp_path / "features"
    done = _run(sys.executable, "experiments/diagnostics/r2_features.py", f"run_dir={smoke_pipeline}", f"out={out}", *SMOKE,
                "tests=2", "budget.eval_max_steps=30", f"hydra.run.dir={tmp_path / 'hydra'}", timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    block = json.loads((out / "r2_features.json").read_text())["runs"]["."]
    assert (out / "r2_features.md").read_text().count("\n| ") == len(block["links"]) + 1 + 2
    t = block["trigger"]
    assert t["triggered"] == t["with_contact"] + t["distance_only"] == block["steps"] <= t["active"]
