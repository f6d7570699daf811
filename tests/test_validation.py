"""Bad input to any entry point: one line on stderr naming the field (or file) and what is allowed, exit code
2, no traceback, before any env is built or any training starts; code-running pickles among them.

Every case runs through its script's real Hydra entry point, all of them in one helper process (each fails
in well under a second); one runs as its own process to check the interpreter's exit code."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from conftest import CONFIG_DIR, run_entry_points
from test_safety import Payload, c1_weights
from snakerl.training.rundir import lock

ROOT = Path(CONFIG_DIR).parent
TRAIN = ["stage=pretrain", "budget=smoke"]

# (id, script, argv, text the message must contain); {tmp} is the test's directory, {run} a run directory with
# a good 4-link pretrain/c1.pt, {file} a plain file, {busy} a run directory another process holds, {used} one
# started with seed=0, {empty}/{cut} runs whose pretrain/checkpoint.pt is empty/truncated, {evil} a run whose
# pretrain/c1.pt holds real weights and a code-running pickle in an extra key, {evil_resume} one whose
# pretrain/checkpoint.pt is a code-running pickle
CASES = [
    ("evil_c1_evaluate", "evaluate.py", ["run_dir={evil}"], "{evil}/pretrain/c1.pt is refused"),
    ("evil_c1_record", "record.py", ["run_dir={evil}", "controller=ppoc_cpg", "steps=5", "out={tmp}/evil.rrd"],
     "{evil}/pretrain/c1.pt is refused"),
    ("evil_checkpoint_resume", "train.py", [*TRAIN, "run_dir={evil_resume}"],
     "{evil_resume}/pretrain/checkpoint.pt is refused"),
    ("control_dt_inf", "train.py", [*TRAIN, "env.control_dt=inf"], "env.control_dt"),
    ("physics_dt_nan", "train.py", [*TRAIN, "env.physics_dt=nan"], "env.physics_dt"),
    ("kf_max_inf", "train.py", [*TRAIN, "env.cpg.kf_max=inf"], "env.cpg.kf_max"),
    ("max_torque_1e3", "train.py", [*TRAIN, "env.robot.pneumatics.max_torque=1e3"], "env.robot.pneumatics.max_torque"),
    ("lr_inf", "train.py", [*TRAIN, "algo.ppo.lr=inf"], "algo.ppo.lr"),
    ("physics_backend", "train.py", [*TRAIN, "env.physics.backend=bullet"], "env.physics.backend='bullet' is invalid"),
    ("entropy_nan", "train.py", [*TRAIN, "algo.ppo.entropy_coef=nan"], "algo.ppo.entropy_coef"),
    ("clip_1e30", "train.py", [*TRAIN, "algo.ppo.clip_epsilon=1e30"], "algo.ppo.clip_epsilon"),
    ("gamma_2", "train.py", [*TRAIN, "algo.ppo.gamma=2"], "algo.ppo.gamma"),
    ("curriculum_neg", "train.py", [*TRAIN, "algo.curriculum_success=-5"], "algo.curriculum_success"),
    ("fp_eval_frames_0", "train.py", [*TRAIN, "algo.fp.eval_frames=0"], "algo.fp.eval_frames"),
    ("fpb_1e12", "train.py", [*TRAIN, "budget.frames_per_batch=1e12"], "budget.frames_per_batch"),
    ("fpb_huge_int", "train.py", [*TRAIN, "budget.frames_per_batch=1000000000000"], "budget.frames_per_batch"),
    ("num_envs_0", "train.py", [*TRAIN, "budget.num_envs=0"], "budget.num_envs"),
    ("device_cuda7", "train.py", [*TRAIN, "device=cuda:7"], "device"),
    ("seed_neg", "train.py", [*TRAIN, "seed=-1"], "seed"),
    ("seed_abc", "train.py", [*TRAIN, "seed=abc"], "seed"),
    ("env_nowhere", "train.py", [*TRAIN, "env=nowhere"], "env"),
    ("unknown_key", "train.py", [*TRAIN, "foo=1"], "foo"),
    ("resume_maybe", "train.py", [*TRAIN, "resume=maybe"], "resume"),
    ("hidden_0", "train.py", [*TRAIN, "controller.hidden=0"], "controller.hidden"),
    ("init_log_std_inf", "train.py", [*TRAIN, "controller.init_log_std=inf"], "controller.init_log_std"),
    ("goal_level_9", "train.py", [*TRAIN, "env.goal.level=9"], "env.goal.level"),
    ("run_dir_file", "train.py", [*TRAIN, "run_dir={file}"], "run_dir"),
    ("run_dir_busy", "train.py", [*TRAIN, "run_dir={busy}"], "pid {pid}"),
    ("resume_other_seed", "train.py", [*TRAIN, "run_dir={used}", "seed=1"], "seed (0 -> 1)"),
    ("resume_other_budget", "train.py", [*TRAIN, "run_dir={used}", "budget.pretrain_frames=1024"],
     "budget.pretrain_frames"),
    ("checkpoint_empty", "train.py", [*TRAIN, "run_dir={empty}"], "{empty}/pretrain/checkpoint.pt"),
    ("checkpoint_cut", "train.py", [*TRAIN, "run_dir={cut}"], "{cut}/pretrain/checkpoint.pt"),
    ("eval_tests_0", "evaluate.py", ["run_dir={run}", "tests=0"], "tests"),
    ("eval_tests_neg", "evaluate.py", ["run_dir={run}", "tests=-1"], "tests=-1"),
    ("eval_out_file", "evaluate.py", ["run_dir={run}", "out={file}"], "out="),
    ("eval_run_dir_file", "evaluate.py", ["run_dir={file}"], "run_dir"),
    ("eval_six_links", "evaluate.py", ["run_dir={run}", "env.robot.n_links=6"], "{run}/pretrain/c1.pt"),
    ("eval_c1_empty", "evaluate.py", ["run_dir={c1_empty}"], "{c1_empty}/pretrain/c1.pt"),
    ("eval_c1_cut", "evaluate.py", ["run_dir={c1_cut}"], "{c1_cut}/pretrain/c1.pt"),
    ("record_out_dir", "record.py", ["run_dir={run}", "controller=ppoc_cpg", "out={tmp}"], "out="),
    ("record_steps_0", "record.py", ["run_dir={run}", "controller=ppoc_cpg", "steps=0"], "steps"),
    ("record_tests_neg", "record.py", ["run_dir={run}", "controller=ppoc_cpg", "tests=-1"], "tests=-1"),
    ("record_c1_cut", "record.py", ["run_dir={c1_cut}", "controller=ppoc_cpg"], "{c1_cut}/pretrain/c1.pt"),
    ("gait_out_dir", "record.py", ["out={tmp}"], "out="),
    ("aggregate_file", "aggregate.py", ["sweep_dir={file}"], "sweep_dir"),
    ("stage_unknown", "train.py", ["stage=warmup", "budget=smoke", "run_dir={tmp}/never"], "stage='warmup'"),
    ("controller_unknown", "train.py", [*TRAIN, "controller.name=mlp", "run_dir={tmp}/never"], "controller='mlp'"),
    ("controller_target_missing", "train.py", [*TRAIN, "controller.name=mlp", "controller._target_=no.such.spec",
                                               "run_dir={tmp}/never"], "controller._target_='no.such.spec'"),
    ("layout_unknown", "evaluate.py", ["run_dir={run}", "env.obstacles.layout=maze"], "env.obstacles.layout='maze'"),
    ("scenario_role_unknown", "train.py", [*TRAIN, "scenarios.train=nowhere", "run_dir={tmp}/never"], "env"),
    ("export_format_unknown", "export.py", ["run_dir={run}", "stage=pretrain", "format=tflite"], "format='tflite'"),
    ("export_run_dir_missing", "export.py", ["run_dir={tmp}/nowhere", "format=onnx"], "run_dir='{tmp}/nowhere'"),
    ("export_stage_missing", "export.py", ["run_dir={run}", "stage=vanilla", "format=pt2"], "stage_dir="),
    ("export_no_networks", "export.py", ["run_dir={used}", "stage=pretrain", "format=onnx"], "{used}/pretrain/c1.pt"),
    ("export_c1_cut", "export.py", ["run_dir={c1_cut}", "stage=pretrain", "format=pt2"], "{c1_cut}/pretrain/c1.pt"),
    ("export_out_suffix", "export.py", ["run_dir={run}", "stage=pretrain", "format=onnx", "out={tmp}/a.pt2"],
     "out='{tmp}/a.pt2'"),
]
SUBPROCESS = ("control_dt_inf",)


@pytest.fixture(scope="module")
def places(tmp_path_factory) -> dict[str, str]:
    tmp = tmp_path_factory.mktemp("bad_inputs")
    run = tmp / "run"
    (run / "pretrain").mkdir(parents=True)
    torch.save({"c1": c1_weights()}, run / "pretrain" / "c1.pt")
    good = (run / "pretrain" / "c1.pt").read_bytes()
    made = {"tmp": tmp, "run": run, "file": tmp / "a_file", "busy": tmp / "busy", "used": tmp / "used"}
    made["file"].write_text("not a directory\n")
    for name, content in (("empty", b""), ("cut", good[: len(good) // 2])):
        (tmp / name / "pretrain").mkdir(parents=True)
        (tmp / name / "pretrain" / "checkpoint.pt").write_bytes(content)
        (tmp / f"c1_{name}" / "pretrain").mkdir(parents=True)
        (tmp / f"c1_{name}" / "pretrain" / "c1.pt").write_bytes(content)
        made[name], made[f"c1_{name}"] = tmp / name, tmp / f"c1_{name}"
    made["busy"].mkdir()
    made["marker"], made["evil"], made["evil_resume"] = tmp / "payload_ran", tmp / "evil", tmp / "evil_resume"
    (made["evil"] / "pretrain").mkdir(parents=True)
    torch.save({"c1": c1_weights(), "notes": Payload(made["marker"])}, made["evil"] / "pretrain" / "c1.pt")
    (made["evil_resume"] / "pretrain").mkdir(parents=True)
    torch.save({"state": Payload(made["marker"])}, made["evil_resume"] / "pretrain" / "checkpoint.pt")
    return {k: str(v) for k, v in made.items()} | {"pid": str(os.getpid())}


def files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def bad_results(places, tmp_path_factory) -> dict[str, tuple[int, str]]:
    # first, {used} is started with seed 0 and stops at once on its empty checkpoint, after writing run.json
    used = Path(places["used"])
    (used / "pretrain").mkdir(parents=True)
    (used / "pretrain" / "checkpoint.pt").write_bytes(b"")
    cases = [("train.py", [*TRAIN, f"run_dir={used}"])]
    cases += [(script, [a.format(**places) for a in argv]) for _, script, argv, _ in CASES]
    places["files_before"] = files(Path(places["tmp"]))
    with lock(Path(places["busy"])):  # held by this process while the helper tries to train there
        (code, err), *results = run_entry_points(cases, tmp_path_factory.mktemp("hydra"))
    assert code == 2 and "checkpoint.pt" in err and (used / "run.json").exists(), err
    return {case[0]: result for case, result in zip(CASES, results)}


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_input_one_line_exit_2(case, bad_results, places):
    name, script, argv, expected = case
    code, err = bad_results[name]
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and lines[0].startswith("error: "), err
    assert expected.format(**places) in lines[0], err
    assert "allowed" in lines[0] or "refused" in lines[0], err


def test_code_running_pickles_never_ran(bad_results, places):
    """evaluate, record and a resumed train refused the planted pickles (above) and their payload never ran."""
    assert all(bad_results[name][0] == 2 for name in ("evil_c1_evaluate", "evil_c1_record", "evil_checkpoint_resume"))
    assert not Path(places["marker"]).exists()
    assert not (Path(places["tmp"]) / "evil.rrd").exists()


def test_bad_inputs_left_no_training_behind(bad_results, places):
    """No case got as far as training: the only new files are the run records of the train cases."""
    new = files(Path(places["tmp"])) - places["files_before"]
    assert {Path(p).name for p in new} <= {"run.json", "run.lock"}, new


@pytest.mark.parametrize("name", SUBPROCESS)
def test_bad_input_process_exit_code(name, places, tmp_path):
    _, script, argv, expected = next(c for c in CASES if c[0] == name)
    proc = subprocess.run([sys.executable, str(ROOT / "experiments" / script), *[a.format(**places) for a in argv],
                           f"hydra.run.dir={tmp_path}"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.strip().startswith("error: ") and expected.format(**places) in proc.stderr


def test_hydra_full_error_0_keeps_the_one_line_error(tmp_path):
    """Hydra turns full tracebacks on for HYDRA_FULL_ERROR=1 only; 0 is off, and the error stays one line."""
    proc = subprocess.run([sys.executable, str(ROOT / "experiments" / "train.py"), *TRAIN, "seed=abc",
                           f"hydra.run.dir={tmp_path}"], cwd=ROOT, capture_output=True, text=True, timeout=120,
                          env=os.environ | {"HYDRA_FULL_ERROR": "0"})
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "seed" in proc.stderr
