"""Evaluation: paired bootstrap, R2's contact split, the R2-neutral ablation, reproducibility across threads."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from snakerl.config import ConfigError, to_object
from snakerl.evaluation.metrics import paired_difference, pool_tests, r2_response
from snakerl.evaluation.runner import PAPER_ROWS, ROWS, check_trained_settings, evaluate_run
from snakerl.machine import fingerprint
from snakerl.controllers import build_controller, hold_r2_neutral
from snakerl.controllers.r2 import zeta_entries

ROOT = Path(__file__).resolve().parent.parent
SEED0 = ROOT / "results" / "paper" / "seed0"


def record(success: list[bool], duration: float = 10.0) -> dict:
    n = len(success)
    return {"success": np.array(success), "failure": np.where(success, 0, 1), "stalled": np.zeros(n, dtype=bool),
            "duration_s": np.full(n, duration), "jam_time_s": np.zeros(n), "head_path_m": np.full(n, 1.0),
            "com_path_m": np.full(n, 0.8)}


def test_paired_bootstrap_pairs_the_same_tasks():
    """b fails exactly where a fails, plus 4 more of 40 tasks: the difference is 0.1 and, because both are
    resampled on the same tasks, its interval stays within [0, 0.2] although each rate alone varies far more."""
    rng = np.random.default_rng(1)
    a_ok = rng.random(40) < 0.6
    b_ok = a_ok.copy()
    b_ok[np.flatnonzero(a_ok)[:4]] = False
    d = paired_difference(record(list(a_ok)), record(list(b_ok)), seed=0)
    assert d["success_rate"] == pytest.approx(0.1) and d["tests"] == 40
    lo, hi = d["ci95"]["success_rate"]
    assert 0.0 < lo <= 0.1 <= hi <= 0.2
    same = paired_difference(record(list(a_ok)), record(list(a_ok)), seed=0)
    assert same["success_rate"] == 0.0 and same["ci95"]["success_rate"] == [0.0, 0.0]
    assert same["avg_time_per_goal"] == 0.0
    with pytest.raises(ValueError, match="differ in length"):
        paired_difference(record([True]), record([True, False]))


def test_pool_tests_concatenates_runs_in_order():
    pooled = pool_tests([record([True, False]), record([False])])
    assert pooled["success"].tolist() == [True, False, False] and pooled["duration_s"].shape == (3,)


def test_r2_response_splits_by_f1_sign():
    samples = np.array([[-1.0, 0.7, 0.6], [-0.5, 0.9, 0.8], [0.4, 0.2, 0.3], [0.0, 0.5, 0.5], [0.0, 0.6, 0.5]])
    r2 = r2_response(samples)
    assert r2["steps"] == {"f1_neg": 2, "f1_pos": 1, "no_contact": 2}
    assert r2["head_u2"]["f1_neg"] == pytest.approx(0.8) and r2["head_u2"]["f1_pos"] == pytest.approx(0.2)
    assert r2["head_u"]["f1_neg"] == pytest.approx(0.7) and r2["head_u2"]["no_contact"] == pytest.approx(0.55)
    hist = r2["u2_minus_half_histogram"]
    assert [sum(hist[c]) for c in ("f1_neg", "f1_pos", "no_contact")] == [2, 1, 2]
    assert r2_response(samples[:1])["head_u2"]["f1_pos"] is None


def test_r2_neutral_keeps_c1_and_the_mixer(env_config):
    """Holding R2 at u2 = 0.5: C1's outputs are those of the full policy, and the mixed input is
    w1 u1 + w2 0.5 on triggered rows and u1 elsewhere."""
    with initialize_config_dir(version_base="1.3", config_dir=str(ROOT / "configs")):
        cfg = to_object(compose(config_name="config"))
    env_cfg = env_config("train")
    torch.manual_seed(0)
    controller = build_controller(cfg.controller, env_cfg)
    with torch.no_grad():
        output_layer = [m for m in controller["r2_actor"].modules() if isinstance(m, torch.nn.Linear)][-1]
        output_layer.bias.fill_(3.0)  # a learned-looking R2: u2 ~ 0.95
    n = env_cfg.robot.n_links
    obs = torch.randn(4, 4 + n + n + 2 + 2 * (n + 1) + 2)
    td = TensorDict({**zeta_entries(obs, n), "event": torch.tensor([[True], [False]] * 2)}, batch_size=[4])
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        full = controller.policy(td.clone())
        neutral = hold_r2_neutral(controller)(td.clone())
    torch.testing.assert_close(neutral["c1_action"], full["c1_action"])
    assert (neutral["tonic_r2"] == 0.5).all() and not torch.allclose(full["tonic_r2"], neutral["tonic_r2"])
    u1, event = neutral["tonic_c1"], neutral["event"]
    w1, w2 = cfg.controller.mixing.w1, cfg.controller.mixing.w2
    torch.testing.assert_close(neutral["tonic_mixed"], torch.where(event, w1 * u1 + w2 * 0.5, u1))
    with pytest.raises(ValueError, match="contact_aware"):
        hold_r2_neutral(build_controller(replace(cfg.controller, name="ppoc_cpg"), env_cfg))


def test_evaluation_refuses_a_mixer_or_trigger_the_run_was_not_trained_with(tmp_path):
    """The mixer and the event trigger have no weights: a run trained with other mixing weights, or with another
    detection distance, would load and run silently, so the run's record (a
    forced resume's change included) decides."""
    with initialize_config_dir(version_base="1.3", config_dir=str(ROOT / "configs")):
        cfg = to_object(compose(config_name="config"))
    env_cfg = cfg.env
    run = tmp_path / "run"
    run.mkdir()
    changed = {"controller.mixing.w1": [0.5, 0.3], "controller.mixing.w2": [0.5, 0.7],
               "env.train.event.detection_distance": [0.08, 0.03]}
    (run / "run.json").write_text(json.dumps({"config": {"controller": {"mixing": {"w1": 0.5, "w2": 0.5}}},
                                              "resumes": [{"changed": changed}]}))
    reweighted = replace(cfg, controller=replace(cfg.controller, mixing=replace(cfg.controller.mixing, w1=0.3, w2=0.7)))
    near = replace(env_cfg, event=replace(env_cfg.event, detection_distance=0.03))
    with pytest.raises(ConfigError, match=r"controller\.mixing\.w1=0\.5 .*allowed 0\.3"):
        check_trained_settings(cfg, near, run)
    with pytest.raises(ConfigError, match=r"env\.event\.detection_distance=0\.08 .*allowed 0\.03"):
        check_trained_settings(reweighted, env_cfg, run)
    check_trained_settings(reweighted, near, run)
    (run / "run.json").write_text(json.dumps({"config": {"controller": {"mixing": {"w1": 0.5, "w2": 0.5}}}}))
    check_trained_settings(cfg, env_cfg, run)  # a record from before the keys: their defaults


@pytest.mark.skipif(not (SEED0 / "fictitious_play" / "r2.pt").exists(), reason="needs the committed paper run")
def test_metrics_json_is_identical_whatever_the_thread_count(tmp_path):
    """The same evaluation with 1 and 2 MuJoCo threads writes byte-identical metrics.json (3 tasks, 40 steps)."""
    outputs = []
    for threads in (1, 2):
        out = tmp_path / f"threads{threads}"
        with initialize_config_dir(version_base="1.3", config_dir=str(ROOT / "configs")):
            cfg = to_object(compose(config_name="config", overrides=[
                "env=test", f"env.num_threads={threads}", "tests=3", "budget.eval_max_steps=40", f"out={out}"]))
        metrics = evaluate_run(cfg, cfg.env, SEED0)
        trained = {name for name, case in ROWS.items() if case.trained(SEED0)}
        assert set(PAPER_ROWS) <= trained  # a stage still training (checkpoint only) is skipped, not an error
        assert set(metrics["controllers"]) == trained
        assert metrics["machine"] == fingerprint() and metrics["machine"]["packages"]["mujoco"].startswith("4.0")
        outputs.append((out / "metrics.json").read_bytes())
    assert outputs[0] == outputs[1]


@pytest.mark.skipif(not (SEED0 / "fictitious_play" / "r2.pt").exists(), reason="needs the committed paper run")
def test_versus_compares_two_runs_task_by_task(tmp_path):
    """``versus``: the same tasks for another run's paper rows. Against a copy of the run whose obstacle-free C1
    is another network, the pair differs by exactly 0 and the obstacle-free row by what the two networks do."""
    other = tmp_path / "other"
    for stage in ("pretrain", "vanilla", "fictitious_play"):
        (other / stage).mkdir(parents=True)
        for f in (SEED0 / stage).glob("*.pt"):
            (other / stage / f.name).write_bytes(f.read_bytes())
    (other / "pretrain" / "c1.pt").write_bytes((SEED0 / "single_player" / "c1.pt").read_bytes())
    overrides = ["env=test", "env.num_threads=1", "tests=3", "budget.eval_max_steps=40"]
    with initialize_config_dir(version_base="1.3", config_dir=str(ROOT / "configs")):
        cfg, wrong = (to_object(compose(config_name="config", overrides=[*overrides, f"versus={versus}", f"out={out}"]))
                      for versus, out in ((other, tmp_path / "a"), (tmp_path, tmp_path / "b")))
    with pytest.raises(ConfigError, match=r"versus=.* is invalid: allowed a run or sweep directory"):
        evaluate_run(wrong, wrong.env, SEED0)
    assert not (tmp_path / "b").exists()  # refused before any test ran
    metrics = evaluate_run(cfg, cfg.env, SEED0)
    paired, theirs = metrics["paired"], metrics["versus"]["controllers"]
    assert set(theirs) == set(PAPER_ROWS) and metrics["versus"]["runs"] == ["."]  # the paper rows the run has
    same = paired["obstacle_aware_ppoc_cpg_minus_versus"]
    assert all(same[k] == 0.0 for k in ("success_rate", "avg_linear_velocity", "jam_ratio"))
    assert same["ci95"]["avg_linear_velocity"] == [0.0, 0.0] and same["tests"] == 3
    free = paired["obstacle_free_ppoc_cpg_minus_versus"]
    ours = metrics["controllers"]["obstacle_free_ppoc_cpg"]["avg_linear_velocity"]
    assert free["avg_linear_velocity"] == pytest.approx(ours - theirs["obstacle_free_ppoc_cpg"]["avg_linear_velocity"])
    assert free["avg_linear_velocity"] != 0.0
    assert "_minus_versus" in (tmp_path / "a" / "table.md").read_text()
