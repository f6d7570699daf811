"""A run directory is used by one run at a time, a killed run's lock does not block its resume, and a resume
with other result-changing settings stops naming the keys (resume=force goes on and notes it in run.json)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from conftest import CONFIG_DIR
from snakerl.config import ROLES, ConfigError, to_object
from snakerl.training.rundir import LOCK, RUN_INFO, check_settings, claim, differences, lock, recorded_settings, settings

HOLD = """
import sys, time
sys.path.insert(0, sys.argv[2])
from pathlib import Path
from snakerl.training.rundir import lock
with lock(Path(sys.argv[1])):
    print("locked", flush=True)
    time.sleep(600)
"""


def run_settings(*overrides: str) -> dict:
    """The settings train.py records for these overrides (its env.* overrides applied to every scenario)."""
    with initialize_config_dir(version_base="1.3", config_dir=CONFIG_DIR):
        raw = compose(config_name="config", overrides=list(overrides))
        env_overrides = [o for o in overrides if o.startswith("env.")]
        envs = {name: to_object(compose(config_name="config", overrides=[f"env={name}", *env_overrides])).env
                for name in ROLES}
    return settings(raw, envs)


def test_second_run_is_refused_with_the_holders_pid(tmp_path):
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(tmp_path), str(Path(CONFIG_DIR).parent)],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(ConfigError, match=f"in use by another run \\(pid {holder.pid}\\)"):
            with lock(tmp_path):
                pass
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    # the holder was killed: its lock file stays, naming a dead pid, and blocks nothing
    assert (tmp_path / LOCK).read_text().strip() == str(holder.pid)
    with lock(tmp_path):
        assert (tmp_path / LOCK).read_text().strip() == str(os.getpid())


def test_lock_is_released_when_the_run_ends(tmp_path):
    with lock(tmp_path):
        with pytest.raises(ConfigError, match=str(os.getpid())):
            with lock(tmp_path):  # a second holder, even in this process (a sweep's next job), is refused
                pass
    with lock(tmp_path):
        pass


def test_resume_with_other_settings_names_the_keys(tmp_path):
    base = ("stage=pretrain", "budget=smoke")
    check_settings(tmp_path, run_settings(*base), force=False)
    recorded = json.loads((tmp_path / RUN_INFO).read_text())
    assert recorded["config"]["seed"] == 0 and recorded["config"]["env"]["free"]["scenario"] == "free"

    # what does not change the result: where it runs, its stage, the physics thread count, evaluation size
    check_settings(tmp_path, run_settings(*base, "run_dir=elsewhere", "stage=pipeline", "env.num_threads=1",
                                          "budget.eval_tests=7"), force=False)
    for override, key in (("seed=1", "seed"), ("algo.ppo.lr=0.001", "algo.ppo.lr"),
                          ("budget.pretrain_frames=1024", "budget.pretrain_frames"),
                          ("env.cpg.kf_max=0.9", "env.free.cpg.kf_max"), ("controller=ppoc_cpg", "controller.name")):
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
            check_settings(tmp_path, run_settings(*base, override), force=False)
    assert json.loads((tmp_path / RUN_INFO).read_text()) == recorded

    check_settings(tmp_path, run_settings(*base, "seed=1", "budget.pretrain_frames=1024"), force=True)
    info = json.loads((tmp_path / RUN_INFO).read_text())
    assert info["config"] == recorded["config"]  # the settings it was started with stay recorded
    [forced] = info["resumes"]
    assert forced["forced"] and forced["changed"] == {"budget.pretrain_frames": [512, 1024], "seed": [0, 1]}


def test_a_controller_trained_alone_keeps_its_settings_beside_its_stage(tmp_path):
    """stage=train into a run of another controller: the shared settings are checked against the run's run.json,
    the controller's against its stage's controller.json."""
    base = ("budget=smoke",)
    check_settings(tmp_path, run_settings(*base, "stage=pipeline"), force=False)  # the paper's pipeline ran here
    alone = run_settings(*base, "stage=train", "controller=ppoc_cpg", "controller.hidden=16")
    with claim(tmp_path, alone, own_stage="train_ppoc_cpg"):
        pass
    own = json.loads((tmp_path / "train_ppoc_cpg" / "controller.json").read_text())["config"]
    assert own == {"controller": alone["controller"]}
    with pytest.raises(ConfigError, match=r"controller\.hidden \(16 -> 8\).*see its controller\.json"):
        with claim(tmp_path, run_settings(*base, "stage=train", "controller=ppoc_cpg", "controller.hidden=8"),
                   own_stage="train_ppoc_cpg"):
            pass
    with pytest.raises(ConfigError, match=r"seed \(0 -> 1\).*see its run\.json"):  # the shared ones still count
        with claim(tmp_path, run_settings(*base, "stage=train", "controller=ppoc_cpg", "controller.hidden=16",
                                          "seed=1"), own_stage="train_ppoc_cpg"):
            pass


def test_claim_cleans_temps_of_killed_writes_and_refuses_an_unreadable_record(tmp_path):
    stale = tmp_path / "pretrain" / ".checkpoint.pt.x1y2z3w4.tmp"
    stale.parent.mkdir()
    stale.write_bytes(b"half a checkpoint")
    with claim(tmp_path, run_settings("stage=pretrain")):
        assert not stale.exists()
    (tmp_path / RUN_INFO).write_text("{not json")
    with pytest.raises(ConfigError, match=RUN_INFO):
        with claim(tmp_path, run_settings("stage=pretrain")):
            pass



def test_a_forced_larger_budget_extends_a_finished_phase(tmp_path, env_config):
    """resume=force with a larger frame budget (budget.pretrain_frames, say) reopens a phase that ended on its
    budget, so extending a run on purpose trains on; the same budget leaves it finished."""
    from test_guards import FRAMES, pretrain_trainer

    trainer, _ = pretrain_trainer(tmp_path, env_config("free"))
    record = trainer.phase("pretrain", "C1", FRAMES)
    assert record["done"] and record["ended_by"] == "budget" and record["frames"] == FRAMES
    again, _ = pretrain_trainer(tmp_path, env_config("free"))
    assert again.phase("pretrain", "C1", FRAMES)["frames"] == FRAMES and again.state.iteration == 1
    longer, _ = pretrain_trainer(tmp_path, env_config("free"))
    assert longer.phase("pretrain", "C1", 2 * FRAMES)["frames"] == 2 * FRAMES and longer.state.iteration == 2


def test_a_resume_tolerates_retired_knobs_at_their_kept_value_and_new_settings_at_their_default(tmp_path):
    """A run directory recorded before the lean core (its run.json has the retired knobs, and lacks the settings
    added since) resumes, as long as each retired knob holds the value today's code behaves as."""
    current = run_settings("stage=pretrain", "budget=paper")
    old = json.loads(json.dumps(current))
    old["controller"] |= {"r2_mirror": False, "r2_inputs": "all"}
    old["controller"]["mixing"]["mode"] = "linear"
    old["algo"]["fp"] |= {"stop_rule": "interval", "critic_warmup": False, "frozen_player": ["sampling", "sampling"]}
    for env in old["env"].values():
        env["reward"]["w_fail"] = 0.0
        env["jam"]["reading"] = "gait_mean"
    del old["scenarios"], old["budget"]["train_frames"], old["controller"]["_target_"]
    (tmp_path / RUN_INFO).write_text(json.dumps({"config": old, "resumes": []}))
    check_settings(tmp_path, current, force=False)

    old["controller"]["mixing"]["mode"] = "residual"  # a run trained with a retired value does not resume
    old["budget"]["train_frames"] = 7  # nor one whose new setting differs from today's
    (tmp_path / RUN_INFO).write_text(json.dumps({"config": old, "resumes": []}))
    with pytest.raises(ConfigError, match=r"budget\.train_frames \(7 -> 1500000\), controller\.mixing\.mode"):
        check_settings(tmp_path, current, force=False)


def test_the_committed_table_i_runs_resume_under_todays_settings():
    """results/paper/seed0 was trained before the lean core: its record (the first start with its forced resumes'
    changes) matches today's defaults."""
    recorded = recorded_settings(Path(CONFIG_DIR).parent / "results" / "paper" / "seed0")
    assert differences(recorded, run_settings("seed=0", "budget=paper")) == {}
