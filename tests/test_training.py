"""Training machinery: players freeze each other, R2 learns from event steps only, checkpoints are atomic and a
killed run resumes bit-exactly, the smoke CLI runs, bad settings fail with one line naming the field."""

from __future__ import annotations

import copy
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from snakerl import make_env
from snakerl.config import BudgetConfig, ControllerConfig, PPOConfig
from snakerl.controllers import build_controller
from snakerl.training import checkpoint as ckpt_module
from snakerl.training.checkpoint import load, save_atomic
from snakerl.training.learners import make_learner
from snakerl.training.loop import CHECKPOINT, Trainer

torch.set_num_threads(1)

ROOT = Path(__file__).resolve().parent.parent
TRAIN = str(ROOT / "experiments" / "train.py")
PPO = PPOConfig(minibatch_size=32, epochs=1)
NUM_ENVS, FRAMES = 2, 64


# ---------------------------------------------------------------------------------------------------- helpers
def snapshot(net: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in net.state_dict().items()}


def same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def changed(before: dict, net: torch.nn.Module) -> bool:
    """Every parameter tensor of ``net`` moved (buffers such as the input scale never do)."""
    params = {k for k, _ in net.named_parameters()}
    now = net.state_dict()
    return all(not torch.equal(before[k], now[k]) for k in params)


@pytest.fixture(scope="module")
def train_env_cfg(env_config):
    # every step counts as an event (the field is closer than 10 m), so R2's actor has something to learn from
    return env_config("train", "env.event.detection_distance=10.0")


@pytest.fixture(scope="module")
def env(train_env_cfg):
    with torch.random.fork_rng():  # any C1 policy: the primer of its memory, which every controller here shares
        c1_policy = build_controller(ControllerConfig(name="ppoc_cpg", hidden=4, layers=2), train_env_cfg).policy
    return make_env(train_env_cfg, NUM_ENVS, seed=0, policy=c1_policy)


def contact_aware(env_cfg, seed: int = 0):
    torch.manual_seed(seed)
    return build_controller(ControllerConfig(name="contact_aware", hidden=16, layers=2), env_cfg)


@pytest.fixture(scope="module")
def batch(env, train_env_cfg):
    """A real batch: the composed policy stepping 2 envs for 32 steps (64 frames), as the collector would."""
    ctl = contact_aware(train_env_cfg)
    env.set_seed(0)
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        td = env.rollout(FRAMES // NUM_ENVS, ctl.policy, break_when_any_done=False)
    assert td["event"].all()
    return ctl, td


# ---------------------------------------------------------------------------------------------------- freezing
def test_phases_freeze_the_other_player(tmp_path, env, train_env_cfg):
    ctl = contact_aware(train_env_cfg)
    learners = {p: make_learner(ctl, p, PPO) for p in ("R2", "C1")}
    budget = BudgetConfig(num_envs=NUM_ENVS, frames_per_batch=FRAMES, checkpoint_every=1)
    trainer = Trainer(tmp_path, env, ctl, learners, budget, seed=0)
    r2_nets = ("r2_actor", "r2_critic")

    before = {k: snapshot(v) for k, v in ctl.networks.items()}
    record = trainer.phase("R1", "R2", FRAMES)
    assert record["done"] and record["frames"] == FRAMES
    assert same(before["c1"], ctl["c1"].state_dict())  # bit-identical
    assert all(changed(before[k], ctl[k]) for k in r2_nets)
    assert not any(p.requires_grad for p in ctl["c1"].parameters())
    assert all(p.requires_grad for k in r2_nets for p in ctl[k].parameters())
    assert "R2/loss_objective" in trainer.state.history[-1]

    before = {k: snapshot(v) for k, v in ctl.networks.items()}
    trainer.phase("C1", "C1", FRAMES)
    assert all(same(before[k], ctl[k].state_dict()) for k in r2_nets)
    assert changed(before["c1"], ctl["c1"])
    assert all(p.requires_grad for p in ctl["c1"].parameters())
    assert not any(p.requires_grad for k in r2_nets for p in ctl[k].parameters())

    before = {k: snapshot(v) for k, v in ctl.networks.items()}
    trainer.phase("evaluation", None, FRAMES)  # nobody learns
    assert all(same(before[k], ctl[k].state_dict()) for k in ctl.networks)
    assert (tmp_path / CHECKPOINT).exists()


def test_learners_touch_only_their_own_player(batch):
    base, td = batch
    for player, own, others in (("R2", ("r2_actor", "r2_critic"), ("c1",)),
                                ("C1", ("c1",), ("r2_actor", "r2_critic"))):
        ctl = copy.deepcopy(base)
        before = {k: snapshot(v) for k, v in ctl.networks.items()}
        make_learner(ctl, player, PPO).update(td.clone())
        assert all(same(before[k], ctl[k].state_dict()) for k in others), player
        assert all(changed(before[k], ctl[k]) for k in own), player


# ---------------------------------------------------------------------------------------------------- masking
def r2_update(base, td, seed: int = 0):
    ctl = copy.deepcopy(base)
    torch.manual_seed(seed)  # the minibatch sampler draws from torch's RNG
    stats = make_learner(ctl, "R2", PPO).update(td)
    return ctl, stats


def test_r2_policy_terms_vanish_without_events(batch):
    base, td = batch
    td = td.clone()
    td["event"] = torch.zeros_like(td["event"])
    before = snapshot(base["r2_actor"])
    ctl, stats = r2_update(base, td)
    assert same(before, ctl["r2_actor"].state_dict())  # no event: no policy gradient at all
    assert changed(snapshot(base["r2_critic"]), ctl["r2_critic"])  # the critic learns from every step
    assert stats["R2/triggered_fraction"] == 0.0
    assert "R2/loss_objective" not in stats


def test_r2_policy_loss_sees_only_event_steps(batch):
    base, td = batch
    td = td.clone()
    event = torch.zeros_like(td["event"])
    event[:, ::3] = True  # a third of the steps
    td["event"] = event
    quiet = ~event.squeeze(-1)

    garbage = td.clone()  # differs from td only in R2's action and log-prob on the quiet steps
    g = torch.Generator().manual_seed(1)
    garbage["r2_action"][quiet] = torch.randn(garbage["r2_action"][quiet].shape, generator=g) * 3
    garbage["r2_log_prob"][quiet] = -torch.rand(garbage["r2_log_prob"][quiet].shape, generator=g) * 20

    ref, stats = r2_update(base, td.clone())
    alt, _ = r2_update(base, garbage)
    assert stats["R2/triggered_fraction"] == pytest.approx(event.float().mean().item())
    assert changed(snapshot(base["r2_actor"]), ref["r2_actor"])
    for name in ("r2_actor", "r2_critic"):
        assert same(ref[name].state_dict(), alt[name].state_dict()), name

    # the same change on an event step does change the update: the comparison above can see a difference
    touched = td.clone()
    touched["r2_action"][0, 0] += 1.0
    other, _ = r2_update(base, touched)
    assert not same(ref["r2_actor"].state_dict(), other["r2_actor"].state_dict())


# ---------------------------------------------------------------------------------------------------- checkpoints
def test_save_atomic_replaces_and_leaves_no_temp_files(tmp_path):
    path = tmp_path / "sub" / "checkpoint.pt"
    save_atomic({"x": torch.arange(3)}, path)
    inode = path.stat().st_ino
    with open(path, "rb") as reader:  # a reader of the old file keeps seeing the old file
        save_atomic({"x": torch.arange(5)}, path)
        assert torch.equal(torch.load(reader, weights_only=True)["x"], torch.arange(3))
    assert path.stat().st_ino != inode  # replaced by a rename, not rewritten in place
    assert torch.equal(load(path)["x"], torch.arange(5))
    assert sorted(p.name for p in path.parent.iterdir()) == ["checkpoint.pt"]


def test_save_atomic_keeps_the_old_file_when_writing_fails(tmp_path, monkeypatch):
    path = tmp_path / "checkpoint.pt"
    save_atomic({"x": torch.arange(3)}, path)
    original = path.read_bytes()

    def broken_save(obj, f):
        f.write(b"half a checkpoint")
        raise KeyboardInterrupt  # e.g. Ctrl-C in the middle of the write

    monkeypatch.setattr(ckpt_module.torch, "save", broken_save)
    with pytest.raises(KeyboardInterrupt):
        save_atomic({"x": torch.arange(5)}, path)
    monkeypatch.undo()
    assert path.read_bytes() == original
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint.pt"]


def test_trainer_resumes_from_its_checkpoint(tmp_path, env, train_env_cfg):
    """In-process: a Trainer built on a directory with a checkpoint restores networks, optimisers and counters."""
    budget = BudgetConfig(num_envs=NUM_ENVS, frames_per_batch=FRAMES, checkpoint_every=1)
    ctl = contact_aware(train_env_cfg, seed=0)
    learners = {"C1": make_learner(ctl, "C1", PPO)}
    ended = []
    Trainer(tmp_path, env, ctl, learners, budget, seed=3).phase("C", "C1", FRAMES, on_end=lambda: ended.append(1))
    assert ended == [1]
    fresh = contact_aware(train_env_cfg, seed=1)
    fresh_learners = {"C1": make_learner(fresh, "C1", PPO)}
    resumed = Trainer(tmp_path, env, fresh, fresh_learners, budget, seed=3)
    assert resumed.state.iteration == 1 and resumed.state.frames == FRAMES
    assert resumed.state.phases["C"]["done"]
    assert all(same(ctl[k].state_dict(), fresh[k].state_dict()) for k in ctl.networks)
    assert str(fresh_learners["C1"].optimizer.state_dict()) == str(learners["C1"].optimizer.state_dict())
    # a finished phase is not run again, nor its end hook (a snapshot would hold the resumed networks)
    assert resumed.phase("C", "C1", FRAMES, on_end=lambda: ended.append(2))["frames"] == FRAMES
    assert ended == [1]
    assert resumed.state.iteration == 1


class Killed(Exception):
    pass


def pretrain_trainer(run_dir: Path, env_cfg, budget: BudgetConfig) -> tuple[Trainer, object]:
    torch.manual_seed(7)  # the networks' initial weights, as a seeded run would draw them
    ctl = build_controller(ControllerConfig(name="ppoc_cpg", hidden=16, layers=2), env_cfg)
    env = make_env(env_cfg, NUM_ENVS, seed=0, policy=ctl.policy)
    return Trainer(run_dir, env, ctl, {"C1": make_learner(ctl, "C1", PPO)}, budget, seed=3), ctl


def test_interrupted_phase_resumes_bitwise_in_process(tmp_path, env_config, monkeypatch):
    """The resume logic alone: a phase interrupted right after its first checkpoint, finished by a new Trainer
    (new env, new networks) on the same directory, ends bit-identical to an uninterrupted phase."""
    env_cfg = env_config("free")
    budget = BudgetConfig(num_envs=NUM_ENVS, frames_per_batch=FRAMES, checkpoint_every=1)
    whole, ctl_whole = pretrain_trainer(tmp_path / "whole", env_cfg, budget)
    whole.phase("pretrain", "C1", 3 * FRAMES)

    save = Trainer.checkpoint

    def save_then_die(self):
        save(self)
        raise Killed

    monkeypatch.setattr(Trainer, "checkpoint", save_then_die)
    first, _ = pretrain_trainer(tmp_path / "cut", env_cfg, budget)
    with pytest.raises(Killed):
        first.phase("pretrain", "C1", 3 * FRAMES)
    monkeypatch.setattr(Trainer, "checkpoint", save)
    resumed, ctl_resumed = pretrain_trainer(tmp_path / "cut", env_cfg, budget)
    assert resumed.state.iteration == 1
    resumed.phase("pretrain", "C1", 3 * FRAMES)
    assert same(ctl_whole["c1"].state_dict(), ctl_resumed["c1"].state_dict())
    assert resumed.state.iteration == whole.state.iteration == 3
    assert [r["episode_reward"] for r in resumed.state.history] == [r["episode_reward"] for r in whole.state.history]


# ---------------------------------------------------------------------------------------------------- CLI runs
def cli_env() -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    env.pop("HYDRA_FULL_ERROR", None)
    return env


def train_cmd(run_dir: Path, *overrides: str) -> list[str]:
    return [sys.executable, TRAIN, f"run_dir={run_dir}", f"hydra.run.dir={run_dir}/hydra", *overrides]


def start(run_dir: Path, *overrides: str) -> subprocess.Popen:
    """Start train.py; its stderr goes to a temporary file (a pipe nobody reads could fill and block it)."""
    err = tempfile.TemporaryFile(mode="w+")
    proc = subprocess.Popen(train_cmd(run_dir, *overrides), cwd=ROOT, env=cli_env(), stdout=subprocess.DEVNULL,
                            stderr=err, text=True)
    proc.err_file = err
    return proc


def finish(proc: subprocess.Popen, timeout: float = 240) -> tuple[int, str]:
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        raise
    proc.err_file.seek(0)
    err = proc.err_file.read()
    proc.err_file.close()
    return proc.returncode, err


def run_to_end(run_dir: Path, *overrides: str, fresh: bool) -> tuple[int, str]:
    """Run to completion. Other jobs on a shared machine may SIGTERM train.py processes by name; the code under
    test never sends SIGTERM, so such a run is started again (from scratch when ``fresh``, else resumed)."""
    for _ in range(3):
        if fresh:
            shutil.rmtree(run_dir, ignore_errors=True)
        rc, err = finish(start(run_dir, *overrides))
        if rc != -signal.SIGTERM:
            break
    return rc, err


# 16 iterations of 256 frames, a checkpoint after each: a kill up to 1 s after the first one always lands before the
# end (with 4, a quiet machine finished the run first)
RESUME = ("stage=pretrain", "budget=smoke", "budget.pretrain_frames=4096")


@pytest.fixture(scope="module")
def resume_runs(tmp_path_factory):
    """Dir A: uninterrupted. Dir B: SIGKILLed at a random moment after its first checkpoint, then rerun.

    A runs concurrently with B's first attempt (the checkpoints, not the timing, decide what B does)."""
    a = tmp_path_factory.mktemp("run_a")
    b = tmp_path_factory.mktemp("run_b")
    t0 = time.monotonic()
    proc_a = start(a, *RESUME)
    proc_b = start(b, *RESUME)
    ckpt_b = b / "pretrain" / CHECKPOINT
    deadline = time.monotonic() + 180
    while not ckpt_b.exists():
        assert proc_b.poll() is None, f"run B ended before its first checkpoint: {finish(proc_b)}"
        assert time.monotonic() < deadline, "run B wrote no checkpoint in 180 s"
        time.sleep(0.02)
    delay = random.uniform(0.0, 1.0)
    time.sleep(delay)
    killed_early = proc_b.poll() is None
    proc_b.send_signal(signal.SIGKILL)
    rc_b1, _ = finish(proc_b)
    rc_a, err_a = finish(proc_a)
    wall_a = time.monotonic() - t0
    if rc_a == -signal.SIGTERM:  # terminated from outside: run A again, alone
        t0 = time.monotonic()
        rc_a, err_a = run_to_end(a, *RESUME, fresh=True)
        wall_a = time.monotonic() - t0
    assert rc_a == 0, err_a
    killed_state = load(ckpt_b)["state"]  # whatever the kill left must be loadable
    rc_b2, err_b = run_to_end(b, *RESUME, fresh=False)
    assert rc_b2 == 0, err_b
    return {"a": a / "pretrain", "b": b / "pretrain", "rc_b1": rc_b1, "killed_early": killed_early,
            "killed_state": killed_state, "wall_a": wall_a, "delay": delay}


def test_killed_run_resumes_bitwise(resume_runs):
    r = resume_runs
    assert r["killed_early"] and r["rc_b1"] == -signal.SIGKILL
    assert not r["killed_state"]["phases"]["pretrain"]["done"], "the kill came too late to interrupt the run"
    assert not any(p.suffix == ".tmp" for p in r["b"].iterdir())
    c1_a, c1_b = load(r["a"] / "c1.pt"), load(r["b"] / "c1.pt")
    ck_a, ck_b = load(r["a"] / CHECKPOINT), load(r["b"] / CHECKPOINT)
    assert c1_a.keys() == c1_b.keys() == {"c1"}
    diff = [k for k in c1_a["c1"] if not torch.equal(c1_a["c1"][k], c1_b["c1"][k])]
    rewards_a = [row["episode_reward"] for row in ck_a["state"]["history"]]
    rewards_b = [row["episode_reward"] for row in ck_b["state"]["history"]]
    first = next((i + 1 for i, (x, y) in enumerate(zip(rewards_a, rewards_b)) if x != y), None)
    killed_at = r["killed_state"]["iteration"]
    assert not diff, (f"c1.pt differs after resume ({len(diff)} tensors, e.g. {diff[:3]}); B was killed "
                      f"{r['delay']:.2f}s after its first checkpoint, at iteration {killed_at}; the runs' episode "
                      f"rewards first differ at iteration {first} ({'before' if first and first <= killed_at else 'after'}"
                      f" the kill): A {rewards_a} B {rewards_b}")
    for key in ("frames", "iteration", "level", "phases"):
        assert ck_a["state"][key] == ck_b["state"][key], key
    assert ck_a["state"]["frames"] == 4096 and ck_a["state"]["iteration"] == 16
    assert torch.equal(ck_a["torch_rng"], ck_b["torch_rng"])
    assert str(ck_a["learners"]) == str(ck_b["learners"])  # Adam moments and step counts
    assert rewards_a == rewards_b


def assert_stage_outputs(stage_dir: Path, networks: str) -> None:
    for name in (CHECKPOINT, networks, "curves.csv", "curves.png"):
        assert (stage_dir / name).is_file() and (stage_dir / name).stat().st_size > 0, name
    assert len((stage_dir / "curves.csv").read_text().splitlines()) >= 2  # header + one iteration


def test_smoke_pretrain_cli(resume_runs):
    assert resume_runs["wall_a"] < 120
    assert_stage_outputs(resume_runs["a"], "c1.pt")


def test_smoke_vanilla_cli(tmp_path):
    t0 = time.monotonic()
    rc, err = run_to_end(tmp_path, "stage=vanilla", "budget=smoke", fresh=True)
    assert rc == 0, err
    assert time.monotonic() - t0 < 120
    assert_stage_outputs(tmp_path / "vanilla", "vanilla.pt")
    assert set(load(tmp_path / "vanilla" / "vanilla.pt")) == {"vanilla_actor", "vanilla_critic"}


BAD = {
    "controller.mixing.w1=1.5": "controller.mixing.w1",
    "stage=nonsense": "stage",
    "seed=abc": "seed",
    "env.robot.n_links=3": "env.robot.n_links",
    "env.control_dt=0.015": "env.control_dt",
    "budget.frames_per_batch=100": "budget.frames_per_batch",
}


BAD_SETTINGS_HELPER = r"""
import contextlib, io, json, runpy, sys, traceback
from hydra.core.global_hydra import GlobalHydra
train, root, overrides = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
main = runpy.run_path(train)["main"]  # the module's Hydra entry point, not run yet
results = {}
for i, override in enumerate(overrides):
    sys.argv = [train, "stage=pretrain", override, f"run_dir={root}/{i}", f"hydra.run.dir={root}/{i}/hydra"]
    GlobalHydra.instance().clear()
    err, code = io.StringIO(), 0
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            main()
        except SystemExit as exit_:
            code = exit_.code if isinstance(exit_.code, int) else (0 if exit_.code is None else 1)
        except BaseException:  # what would reach the interpreter and print a traceback
            traceback.print_exc()
            code = 1
    results[override] = [code, err.getvalue()]
print(json.dumps(results))
"""


@pytest.fixture(scope="module")
def bad_runs(tmp_path_factory):
    """Every bad setting through the real entry point (hydra.main over sys.argv), in one helper process: each
    run fails during start-up, so one import of torch/torchrl instead of six keeps this cheap."""
    root = tmp_path_factory.mktemp("bad")
    proc = subprocess.run([sys.executable, "-c", BAD_SETTINGS_HELPER, TRAIN, str(root), json.dumps(list(BAD))],
                          cwd=ROOT, env=cli_env(), capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr
    results = json.loads(proc.stdout.strip().splitlines()[-1])
    return {o: (code, err, root / str(i)) for i, (o, (code, err)) in enumerate(results.items())}


@pytest.mark.parametrize("override", list(BAD))
def test_bad_setting_fails_with_one_line(bad_runs, override):
    rc, err, run_dir = bad_runs[override]
    assert rc != 0
    assert "Traceback" not in err, err
    assert BAD[override] in err, err
    assert not (run_dir / "pretrain" / CHECKPOINT).exists()


def test_fictitious_play_stops_only_on_a_settled_value():
    """Algorithm 1's stop test stops only when the change's 95% interval lies inside +-epsilon (and never on an
    unknown error): a small change with a noisy value does not stop it."""
    import math

    from snakerl.training.loop import phase_value
    from snakerl.training.stages import values_settled

    rows = [{"episode_reward": r} for r in (50.0, 110.0, math.nan, 120.0, 130.0)]
    value, sem = phase_value(rows)  # the last three rows, the batch that ended no episode skipped
    assert value == 125.0 and math.isclose(sem, 5.0)  # std 7.07 of two, over sqrt(2)
    assert not values_settled((116.6, 6.0), (119.7, 6.0), 10.0)  # 3.1 + 16.6 > 10
    assert values_settled((116.6, 1.0), (119.7, 1.0), 10.0)  # 3.1 + 2.8 <= 10
    assert not values_settled((116.6, math.nan), (116.6, 1.0), 10.0)
    assert not values_settled((100.0, 0.0), (111.0, 0.0), 10.0)
