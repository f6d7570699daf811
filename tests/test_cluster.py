"""Beyond one machine: a sweep through Hydra's submitit launcher (submitit_local, the SLURM launcher's local
twin) and one run's collection on Ray (collector=ray on a local Ray instance), both through the CLI."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from omegaconf import OmegaConf

ROOT = Path(__file__).resolve().parent.parent
TRAIN = str(ROOT / "experiments" / "train.py")
AGGREGATE = str(ROOT / "experiments" / "aggregate.py")


def cli_env(**extra: str) -> dict:
    """The jobs' processes (submitit's ``python -m submitit.core._submit``) import this checkout's snakerl."""
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    env = dict(os.environ, RERUN_ANALYTICS="0", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONPATH=path, **extra)
    env.pop("HYDRA_FULL_ERROR", None)
    return env


def run(cmd: list[str], cwd: Path, timeout: float = 400, **env: str) -> subprocess.CompletedProcess:
    done = subprocess.run(cmd, cwd=cwd, env=cli_env(**env), capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, (done.returncode, done.stdout[-2000:], done.stderr[:2000], done.stderr[-4000:])
    return done


# ------------------------------------------------------------------------------------------- submitit sweep
def requeued_job_dir(pickle: Path) -> tuple[list[str], Path]:
    """What a requeued job would run, read from its submitit pickle: SLURM runs the same pickle again (on a
    timeout submitit's checkpoint() puts the same callable with the same arguments back in it), and the
    launcher composes the job's config from it the way ``BaseSubmititLauncher.__call__`` does."""
    from hydra.core.singleton import Singleton
    from omegaconf import open_dict
    from submitit.core.utils import DelayedSubmission

    saved = Singleton.get_state()  # the job's Hydra singletons (GlobalHydra, ConfigStore) replace this process's
    try:
        delayed = DelayedSubmission.load(pickle)
        launcher, (overrides, _, job_num, _, singletons) = delayed.function, delayed.args
        Singleton.set_state(singletons)
        cfg = launcher.hydra_context.config_loader.load_sweep_config(launcher.config, list(overrides))
        with open_dict(cfg.hydra.job):
            cfg.hydra.job.num = job_num
        return list(overrides), Path(cfg.hydra.sweep.dir) / str(cfg.hydra.sweep.subdir)
    finally:
        Singleton.set_state(saved)


def test_submitit_sweep_writes_each_jobs_metrics_and_aggregates(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    # What is under test is the launcher's plumbing, not the training: the smallest budget that runs every stage.
    tiny = ["budget.num_envs=2", "budget.frames_per_batch=64", "budget.pretrain_frames=64", "budget.train_frames=64",
            "budget.vanilla_frames=64", "algo.ppo.minibatch_size=64", "algo.fp.eval_frames=64",
            "algo.fp.phase_budget_frames=[64,64]", "algo.fp.max_rounds=1", "budget.eval_max_steps=50"]
    run([sys.executable, TRAIN, "-m", "hydra/launcher=submitit_local", "budget=smoke", *tiny, "seed=0,1"], tmp_path)
    (sweep,) = tmp_path.glob("multirun/*/*")  # Hydra's default sweep dir, relative to the working directory
    for job in ("0", "1"):
        metrics = json.loads((sweep / job / "metrics.json").read_text())
        assert {"obstacle_aware_ppoc_cpg", "obstacle_free_ppoc_cpg", "vanilla_ppo"} <= set(metrics["controllers"])
        overrides = (sweep / job / ".hydra" / "overrides.yaml").read_text()
        assert f"seed={job}" in overrides and "env.num_threads=1" in overrides  # from hydra.launcher.cpus_per_task
        assert json.loads((sweep / job / "pretrain" / "run.json").read_text())["seed"] == int(job)
    run([sys.executable, AGGREGATE, f"sweep_dir={sweep}"], tmp_path)
    summary = json.loads((sweep / "aggregate.json").read_text())
    assert {j["seed"] for j in summary["jobs"].values()} == {0, 1}
    assert all(c["jobs"] == 2 for c in summary["controllers"].values())

    # A job requeued later (SLURM preemption or timeout) must land in its own job directory again, where
    # train.py resumes from the checkpoints: the sweep's ${now:...} timestamp is not evaluated anew.
    time.sleep(1.1)
    cwd = os.getcwd()
    os.chdir(tmp_path)  # the requeued job starts where the sweep was submitted; Hydra's paths are relative
    try:
        for job in ("0", "1"):
            job_id = str(OmegaConf.load(sweep / job / ".hydra" / "hydra.yaml").hydra.job.id)  # set by submitit
            overrides, job_dir = requeued_job_dir(sweep / ".submitit" / job_id / f"{job_id}_submitted.pkl")
            assert f"seed={job}" in overrides and job_dir.resolve() == (sweep / job).resolve()
    finally:
        os.chdir(cwd)


def test_slurm_launcher_config_asks_for_requeue_and_sets_threads():
    """What the SLURM launcher would submit (no SLURM here): resources, requeue, signal, threads per job."""
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    from hydra import compose, initialize_config_dir
    from submitit.slurm.slurm import _make_sbatch_string

    import snakerl.config  # noqa: F401

    with initialize_config_dir(version_base="1.3", config_dir=str(ROOT / "configs")):
        cfg = compose("config", overrides=["hydra/launcher=submitit_slurm", "hydra.sweep.dir=/sweep"],
                      return_hydra_config=True)
    launcher = cfg.hydra.launcher
    assert launcher.max_num_timeout >= 1 and launcher.additional_parameters.requeue is True
    assert str(cfg.hydra.sweeper.params["env.num_threads"]) == str(launcher.cpus_per_task)
    text = _make_sbatch_string(command="python -m submitit.core._submit /sweep/.submitit/%j",
                               folder="/sweep/.submitit/%j", cpus_per_task=launcher.cpus_per_task,
                               mem=f"{launcher.mem_gb}GB", time=launcher.timeout_min,
                               signal_delay_s=launcher.signal_delay_s,
                               additional_parameters=dict(launcher.additional_parameters))
    assert "#SBATCH --requeue" in text and f"#SBATCH --cpus-per-task={launcher.cpus_per_task}" in text
    assert "#SBATCH --signal=USR2@" in text


# ------------------------------------------------------------------------------------------------ ray
RAY = ("stage=pretrain", "budget=smoke", "collector=ray", "collector.workers=2", "collector.num_cpus=2")
FRAMES, ITERATIONS = 512, 2  # budget=smoke: pretrain_frames / frames_per_batch, a checkpoint after each


def test_ray_weight_sync_rendezvous_waits_longer_than_torchrl_s_60_s():
    """snakerl.training.collectors lengthens torchrl's fixed rendezvous timeout (a run resumed on a loaded
    machine stopped with a DistStoreError after its 60 s); the constant must still be the one torchrl's
    Ray weight sync reads, or the longer wait would silently do nothing."""
    import inspect

    from torchrl.weight_update import _ray

    from snakerl.training.collectors import WEIGHT_SYNC_TIMEOUT

    assert _ray._DIST_TIMEOUT == WEIGHT_SYNC_TIMEOUT and WEIGHT_SYNC_TIMEOUT.total_seconds() > 60
    source = inspect.getsource(_ray.RayWeightSyncScheme) + inspect.getsource(_ray.RayTransport)
    assert source.count("_DIST_TIMEOUT") >= 4  # both sides' TCPStore and ProcessGroupGloo


def test_ray_collection_writes_checkpoint_and_curves_and_resumes_after_a_kill(tmp_path):
    """pretrain with 2 Ray workers: SIGKILLed after its first checkpoint, started again with the same run_dir,
    it resumes from the checkpoint and ends with every iteration and frame (not bit-identical: see
    snakerl/training/collectors.py)."""
    pytest.importorskip("ray")
    from snakerl.training.checkpoint import load

    run_dir = tmp_path / "run"
    cmd = [sys.executable, TRAIN, f"run_dir={run_dir}", f"hydra.run.dir={run_dir}/hydra", *RAY]
    ckpt = run_dir / "pretrain" / "checkpoint.pt"
    with tempfile.TemporaryFile(mode="w+") as err:
        proc = subprocess.Popen(cmd, cwd=ROOT, env=cli_env(), stdout=subprocess.DEVNULL, stderr=err,
                                start_new_session=True)  # its own process group: the kill takes Ray's too
        deadline = time.monotonic() + 240
        try:
            while not ckpt.exists():
                assert proc.poll() is None, f"ended before its first checkpoint: {err.seek(0) or err.read()[-3000:]}"
                assert time.monotonic() < deadline, "no checkpoint in 240 s"
                time.sleep(0.05)
            os.killpg(proc.pid, signal.SIGKILL)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    killed = load(ckpt)["state"]
    assert not killed["phases"]["pretrain"]["done"] and 1 <= killed["iteration"] < ITERATIONS
    run(cmd, ROOT)
    state = load(ckpt)["state"]
    assert state["phases"]["pretrain"]["done"] and state["frames"] == FRAMES and state["iteration"] == ITERATIONS
    assert [r["iteration"] for r in state["history"]] == list(range(1, ITERATIONS + 1))
    kept = json.dumps(state["history"][: killed["iteration"]])  # json: NaN rows compare equal
    assert kept == json.dumps(killed["history"])  # what the killed run did is kept
    for name in ("c1.pt", "curves.csv", "curves.png"):
        assert (run_dir / "pretrain" / name).stat().st_size > 0, name
    assert len((run_dir / "pretrain" / "curves.csv").read_text().splitlines()) == 1 + ITERATIONS  # header, rows
    info = json.loads((run_dir / "pretrain" / "run.json").read_text())
    assert info["env_steps"] == FRAMES and info["iterations"] == ITERATIONS
