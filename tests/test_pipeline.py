"""The whole pipeline and a sweep, driven through the Hydra CLI at budget=smoke."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from snakerl.machine import fingerprint


ROOT = Path(__file__).resolve().parent.parent
KEYS = {"jam_ratio", "avg_linear_velocity", "success_rate", "avg_time_per_goal", "tests", "ci95"}


def train(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    return subprocess.run([sys.executable, str(ROOT / "experiments" / "train.py"), *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


def test_pipeline_writes_table_with_ablations_paired_and_r2(smoke_pipeline):
    metrics = json.loads((smoke_pipeline / "metrics.json").read_text())
    assert set(metrics["controllers"]) == {"obstacle_aware_ppoc_cpg", "obstacle_free_ppoc_cpg", "vanilla_ppo",
                                           "single_player_ppoc_cpg", "obstacle_aware_r2_neutral",
                                           "obstacle_aware_c1_only"}
    for name, m in metrics["controllers"].items():
        assert KEYS <= set(m), name
        assert m["tests"] == 2
        assert 0.0 <= m["success_rate"] <= 1.0 and 0.0 <= m["jam_ratio"] <= 1.0
        assert m["avg_linear_velocity"] >= 0.0
        assert set(m["readings"]) == {"velocity", "time_per_goal"}
    assert {"aware_minus_single_player", "aware_minus_r2_neutral", "aware_minus_free"} <= set(metrics["paired"])
    for p in metrics["paired"].values():
        assert p["tests"] == 2 and p["ci95"]["success_rate"][0] <= p["success_rate"] <= p["ci95"]["success_rate"][1]
    r2 = metrics["r2_response"]
    assert set(r2["head_u2"]) == set(r2["head_u"]) == set(r2["steps"]) == {"f1_neg", "f1_pos", "no_contact"}
    assert sum(r2["steps"].values()) > 0
    table = (smoke_pipeline / "table.md").read_text()
    assert "obstacle_aware_ppoc_cpg (paper) | 0.165" in table and "aware_minus_r2_neutral" in table


def test_pipeline_runs_algorithm_1(smoke_pipeline):
    """V^0 from the frozen evaluation, then alternating R- and C-phases, each leaving a snapshot."""
    fp = json.loads((smoke_pipeline / "fictitious_play" / "fictitious_play.json").read_text())
    assert len(fp["V"]) == len(fp["rounds"]) + 1
    assert [r["player"] for r in fp["rounds"]] == ["R2", "C1"][: len(fp["rounds"])]
    snapshots = {p.name for p in (smoke_pipeline / "fictitious_play" / "snapshots").iterdir()}
    assert {"evaluation", "R1"} <= snapshots
    for stage, files in {"pretrain": ["c1.pt"], "vanilla": ["vanilla.pt"], "fictitious_play": ["c1.pt", "r2.pt"],
                         "single_player": ["c1.pt"]}.items():
        for f in files + ["checkpoint.pt", "curves.csv", "curves.png", "run.json"]:
            assert (smoke_pipeline / stage / f).exists(), (stage, f)


def test_sweep_runs_one_job_per_seed(tmp_path):
    result = train("-m", "seed=0,1", "stage=pretrain", "budget=smoke", f"hydra.sweep.dir={tmp_path}")
    assert result.returncode == 0, result.stderr[-3000:]
    for job in ("0", "1"):
        info = json.loads((tmp_path / job / "pretrain" / "run.json").read_text())
        assert info["seed"] == int(job) and info["env_steps"] == 512
        assert info["machines"] == [fingerprint()]  # what a byte-for-byte rerun needs besides the command


def test_damped_single_player_trains_c1_through_the_neutral_mixer(smoke_pipeline, tmp_path):
    """stage=single_player_damped: C1 learns from the pretrained one, for fictitious play's steps, with the
    mixer in the loop and R2 held at 0.5; its evaluation row holds R2 neutral too."""
    import shutil

    import torch
    from hydra import compose, initialize_config_dir

    from snakerl.config import to_object
    from snakerl import make_env
    from snakerl.evaluation.runner import controller_policy
    from snakerl.training.checkpoint import load

    run = tmp_path / "run"
    shutil.copytree(smoke_pipeline, run, ignore=shutil.ignore_patterns("run.lock"))
    done = train("stage=single_player_damped", f"run_dir={run}", "budget=smoke", "algo.fp.epsilon=0",
                 f"hydra.run.dir={tmp_path / 'hydra'}")
    assert done.returncode == 0, done.stderr[-3000:]
    info = json.loads((run / "single_player_damped" / "run.json").read_text())
    assert info["env_steps"] == json.loads((run / "fictitious_play" / "fictitious_play.json").read_text())["frames"]
    learned, pretrained = load(run / "single_player_damped" / "c1.pt")["c1"], load(run / "pretrain" / "c1.pt")["c1"]
    assert any(not torch.equal(learned[k], pretrained[k]) for k in learned)
    with initialize_config_dir(version_base="1.3", config_dir=str(ROOT / "configs")):
        cfg = to_object(compose(config_name="config", overrides=["env=test", "budget=smoke"]))
    policy = controller_policy("single_player_damped", cfg, cfg.env, run)
    td = policy(make_env(cfg.env, num_envs=3, seed=0, policy=policy).reset())
    assert (td.get("tonic_r2") == 0.5).all() and torch.equal(policy.module[0].state_dict()["actor.net.0.weight"],
                                                              learned["actor.net.0.weight"])
