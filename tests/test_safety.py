"""What the project loads cannot run code, what it writes lands only where it is told (atomically), and the
test suite sends no analytics and writes nothing under the user's home."""

from __future__ import annotations

import hashlib
import logging
import os
import pickletools
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

from conftest import CONFIG_DIR, REAL_HOME, TEST_HOME
from snakerl import make_env, mujoco_log
from snakerl.config import to_object
from snakerl.evaluation.plots import FIG8, FIG10, FIG11, scenario_tag
from snakerl.controllers import build_controller
from snakerl.training.checkpoint import CheckpointError, load, remove_stale_temps, write_text_atomic

ROOT = Path(CONFIG_DIR).parent
RERUN = str(Path(sys.executable).with_name("rerun"))


class Payload:
    """Pickles as a call of os.system: loading the file with the full unpickler would create ``marker``."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return os.system, (f"touch {self.marker}",)


def c1_weights() -> dict:
    with initialize_config_dir(version_base="1.3", config_dir=CONFIG_DIR):
        cfg = to_object(compose(config_name="config", overrides=["env=test", "controller=ppoc_cpg"]))
    return build_controller(cfg.controller, cfg.env).networks["c1"].state_dict()


def test_code_running_pickle_is_refused_and_does_not_run(tmp_path):
    """The loader refuses a c1.pt whose extra key runs os.system; the entry points refuse it too (in
    tests/test_validation.py: evaluate, record and a resumed train)."""
    marker = tmp_path / "payload_ran"
    path = tmp_path / "c1.pt"
    torch.save({"c1": c1_weights(), "notes": Payload(marker)}, path)
    with pytest.raises(CheckpointError, match=f"{path} is refused"):
        load(path)
    assert not marker.exists()
    # the planted file really is code-running: its pickle calls os.system (read as opcodes, never executed)
    with zipfile.ZipFile(path) as archive:
        data = archive.read(next(n for n in archive.namelist() if n.endswith("data.pkl")))
    globals_named = {arg for op, arg, _ in pickletools.genops(data) if op.name == "GLOBAL"}
    assert globals_named & {"posix system", "os system", "nt system"}, globals_named


def test_committed_pt_files_load_weights_only():
    paths = sorted((ROOT / "results").rglob("*.pt"))
    assert paths, "no committed .pt files"
    for path in paths:
        obj = load(path)  # weights_only=True
        assert isinstance(obj, dict) and obj, path
        if path.name == "checkpoint.pt":
            assert {"networks", "learners", "torch_rng", "state"} <= obj.keys(), path


# ---------------------------------------------------------------------------------------------------- writes
def tree_digest(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_evaluate_with_out_leaves_run_dir_byte_identical(smoke_pipeline, tmp_path):
    """A held-out layout (4x7 field) evaluated with out= elsewhere: metrics, table and figures (named after
    the scenario) go to out; not one byte under run_dir changes."""
    before = tree_digest(smoke_pipeline)
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, str(ROOT / "experiments" / "evaluate.py"), f"run_dir={smoke_pipeline}",
                           f"out={out}", "budget=smoke", "env.obstacles.rows=4", "env.obstacles.cols=7",
                           f"hydra.run.dir={tmp_path / 'hydra'}"], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert tree_digest(smoke_pipeline) == before
    with initialize_config_dir(version_base="1.3", config_dir=CONFIG_DIR):
        env_cfg = to_object(compose(config_name="config", overrides=["env=test", "env.obstacles.rows=4",
                                                                     "env.obstacles.cols=7"])).env
    tag = scenario_tag(env_cfg)
    assert "4x7" in tag
    names = {p.name for p in out.iterdir()}
    assert {"metrics.json", "table.md", FIG8, f"{Path(FIG10).stem}_{tag}.png", f"{Path(FIG11).stem}_{tag}.png"} <= names


def test_atomic_text_write_keeps_the_old_file_and_stale_temps_are_removed(tmp_path, monkeypatch):
    path = tmp_path / "run.json"
    write_text_atomic("old\n", path)

    class Interrupted(BaseException):
        pass

    def interrupted(self, *args):
        raise Interrupted

    monkeypatch.setattr(os, "fsync", interrupted)
    with pytest.raises(Interrupted):
        write_text_atomic("new\n", path)
    monkeypatch.undo()
    assert path.read_text() == "old\n" and sorted(p.name for p in tmp_path.iterdir()) == ["run.json"]
    # a SIGKILL skips that cleanup: the temporary file of a killed write is removed by the next run
    stale = tmp_path / "pretrain" / ".checkpoint.pt.abc12345.tmp"
    stale.parent.mkdir()
    stale.write_bytes(b"half")
    keep = tmp_path / "pretrain" / "c1.pt"
    keep.write_bytes(b"x")
    assert remove_stale_temps(tmp_path) == [stale]
    assert not stale.exists() and keep.exists()


def test_mujoco_warnings_are_logged_once_per_kind(env_config, tmp_path, monkeypatch, caplog):
    monkeypatch.chdir(tmp_path)
    env = make_env(env_config("free"), num_envs=2, seed=0)
    td = env.reset()
    env.physics.state[:, env.physics.qvel_slice.start] = float("nan")
    before = sum(n for k, n in mujoco_log.counts().items() if "QVEL" in k or "QACC" in k)
    with caplog.at_level(logging.WARNING, logger="snakerl.mujoco"):
        for _ in range(2):
            td["action"] = torch.zeros(2, env.n + 1)
            td = env.step(td)["next"]
            env.physics.state[:, env.physics.qvel_slice.start] = float("nan")
    seen = sum(n for k, n in mujoco_log.counts().items() if "QVEL" in k or "QACC" in k)
    assert seen - before >= 2  # MuJoCo warned for each diverged snake ...
    kinds = [r.getMessage() for r in caplog.records if r.name == "snakerl.mujoco"]
    assert len(kinds) == len({mujoco_log.kind(m) for m in kinds})  # ... and each kind reached the log once
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


# ---------------------------------------------------------------------------------------------------- analytics
def analytics_files(home: Path) -> list[Path]:
    return sorted(p for p in home.rglob("*") if p.is_file() and "rerun" in p.parts)


def test_rerun_cli_sends_no_analytics_and_writes_nothing_under_home(tmp_path):
    """The suite's environment (conftest: CI set, HOME and XDG dirs in a temporary directory) keeps the rerun
    CLI from writing its analytics config or queuing an event; without CI the same call does both."""
    assert Path.home() == TEST_HOME != REAL_HOME
    rrd = tmp_path / "x.rrd"
    import rerun as rr

    rec = rr.RecordingStream("analytics_probe")
    rec.save(str(rrd))
    rec.log("x", rr.Scalars(1.0))
    rec.disconnect()  # finishes the file (footer)
    home_before = analytics_files(TEST_HOME)
    done = subprocess.run([RERUN, "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert analytics_files(TEST_HOME) == home_before == []

    control = tmp_path / "home"  # the same call without CI: the CLI enables analytics and queues an event
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    env.update(HOME=str(control), XDG_CONFIG_HOME=str(control / "c"), XDG_DATA_HOME=str(control / "d"))
    subprocess.run([RERUN, "rrd", "verify", str(rrd)], env=env, capture_output=True, text=True, timeout=60)
    assert analytics_files(control), "the control call wrote no analytics files: this test can no longer tell"
    shutil.rmtree(control)
