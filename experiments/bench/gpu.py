"""Throughput of the mujoco_warp backend on a device: env and physics steps per second at 1k-16k snakes, and the
wall time of one ``budget=paper`` fictitious-play stage; writes one JSON (with the device's name) and prints it.

    python experiments/bench/gpu.py [--device cuda] [--sizes 1024 4096 16384] [--steps 20] [--fp-timeout 420]
                                    [--mujoco] [--out results/bench/gpu.json]
    python experiments/bench/gpu.py --device cpu --sizes 4 16 --steps 3 --fp-budget smoke \
        --fp-overrides budget.num_envs=2 budget.frames_per_batch=16 algo.fp.eval_frames=16 \
        algo.fp.phase_budget_frames=[16,16] algo.ppo.minibatch_size=16     # a smoke check on a CPU

Env steps: ``SnakeEnv.step`` in the train scenario (posts) with a balanced open-loop CPG action, after
``--warmup`` untimed steps (kernel loading, the CUDA graph's capture); on warp the CPG and the pneumatics run on
the device inside each window, and the task rules, reward and observations on torch tensors there;
``window_ms_per_step`` is the physics window, ``host_ms_per_step`` the rest of an env step (the rules, the TensorDict,
Python's own time). Physics steps: as many windows of the host's torques for the same action, stepped
through ``env.physics.step`` on from the env's state, times K per window, times the snakes. ``--mujoco`` adds MuJoCo's C engine (``BatchPhysics``, ``--threads`` threads) at the same sizes.

The fictitious-play stage runs through the CLI in a fresh run directory, after a short pretraining that only
provides its C1 (``budget.pretrain_frames=--fp-pretrain-frames``; the same settings otherwise, as the stage
checks): the stage's wall time, or at ``--fp-timeout`` the env steps it reached (its curves.csv) and their rate.
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[2]


def device_name(device: str) -> str:
    from snakerl.robot.warp_batch import wp  # Warp as the backend sets it up (no banner)

    return wp.get_device(device).name if device.startswith("cuda") else f"cpu ({wp.get_device('cpu').name})"


def throughput(backend: str, device: str, num_envs: int, steps: int, warmup: int, threads: int) -> dict:
    """Env steps/s and physics steps/s of ``num_envs`` snakes on one backend."""
    from torchrl.envs.utils import step_mdp

    from snakerl import make_env

    overrides = [f"env.physics.backend={backend}", f"env.physics.device={device}", f"env.num_threads={threads}"]
    start = time.perf_counter()
    env = make_env("train", num_envs=num_envs, overrides=overrides)
    built = time.perf_counter() - start
    action = torch.tensor([[0.5] * env.n + [0.5]]).expand(num_envs, -1)
    td = env.reset()
    start = time.perf_counter()
    for _ in range(warmup):
        td["action"] = action
        td = step_mdp(env.step(td))
    warm = time.perf_counter() - start
    window = timed_window(env.physics)  # the rest of an env step is what stays on the host
    start = time.perf_counter()
    for _ in range(steps):
        td["action"] = action
        td = step_mdp(env.step(td))
    env_seconds = time.perf_counter() - start
    window_seconds = window()
    # the physics alone: windows of the host's torques for the same action, stepped on from the env's state (on
    # warp the env makes its torques on the device, so a C engine env's CPG and pneumatics make them)
    host = make_env("train", num_envs=num_envs, overrides=["env.num_threads=1"]) if env.on_device else env
    torques = [host._window_torques(*host._inputs(action))[0] for _ in range(steps)]
    start = time.perf_counter()
    for torque in torques:
        env.physics.step(torque)
    physics_seconds = time.perf_counter() - start
    k = torques[0].shape[1]
    return {"backend": backend, "num_envs": num_envs, "build_s": round(built, 2), "warmup_s": round(warm, 2),
            "env_steps_per_s": round(num_envs * steps / env_seconds, 1),
            "physics_steps_per_s": round(num_envs * k * steps / physics_seconds, 1),
            "physics_share_of_env_step": round(physics_seconds / env_seconds, 3),
            "window_ms_per_step": round(1e3 * window_seconds / steps, 3),
            "host_ms_per_step": round(1e3 * (env_seconds - window_seconds) / steps, 3)}


def timed_window(physics):
    """Time every physics window the env runs from now on (with its transfers); returns a reader of the sum."""
    name = "step_actuated" if getattr(physics, "actuation", None) is not None else "step"
    inner, total = getattr(physics, name), [0.0]

    def timed(*args, **kwargs):
        start = time.perf_counter()
        out = inner(*args, **kwargs)
        total[0] += time.perf_counter() - start
        return out

    setattr(physics, name, timed)
    return lambda: total[0]


def fictitious_play_stage(device: str, budget: str, overrides: list[str], pretrain_frames: int,
                          timeout: float) -> dict:
    """Wall time of ``stage=fictitious_play`` on warp at ``budget``, after the pretraining that gives it C1."""
    run = Path(tempfile.mkdtemp(prefix="snakerl-gpu-bench-"))
    common = [f"budget={budget}", "env.physics.backend=warp", f"env.physics.device={device}",
              f"budget.pretrain_frames={pretrain_frames}", "logger=none", *overrides, f"run_dir={run}"]

    def train(stage: str, limit: float | None) -> tuple[float, subprocess.CompletedProcess | None]:
        start = time.perf_counter()
        try:
            proc = subprocess.run([sys.executable, str(ROOT / "experiments" / "train.py"), f"stage={stage}", *common,
                                   f"hydra.run.dir={run}/hydra_{stage}"], cwd=ROOT, capture_output=True,
                                  text=True, timeout=limit)
        except subprocess.TimeoutExpired:
            proc = None
        return time.perf_counter() - start, proc

    pretrain_s, proc = train("pretrain", None)
    if proc.returncode != 0:
        return {"error": "pretraining failed", "stderr": proc.stderr[-2000:]}
    seconds, proc = train("fictitious_play", timeout)
    result = {"budget": budget, "overrides": overrides, "run_dir": str(run), "pretrain_s": round(pretrain_s, 1)}
    if proc is not None and proc.returncode != 0:
        return {**result, "error": "fictitious play failed", "stderr": proc.stderr[-2000:]}
    result.update(wall_time_s=round(seconds, 1), finished=proc is not None)
    curves = run / "fictitious_play" / "curves.csv"
    if curves.exists():
        with curves.open() as f:
            frames = [float(row["frames"]) for row in csv.DictReader(f) if row.get("frames")]
        result["env_steps"] = int(max(frames, default=0))
        result["env_steps_per_s"] = round(result["env_steps"] / seconds, 1)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cuda", help="the Warp device: cuda, cuda:N or cpu")
    parser.add_argument("--sizes", type=int, nargs="+", default=[1024, 4096, 16384], help="snakes per batch")
    parser.add_argument("--steps", type=int, default=20, help="timed control steps per size")
    parser.add_argument("--warmup", type=int, default=3, help="untimed control steps first")
    parser.add_argument("--mujoco", action="store_true", help="also time MuJoCo's C engine at the same sizes")
    parser.add_argument("--threads", type=int, default=2, help="--mujoco: rollout threads")
    parser.add_argument("--fp-budget", default="paper")
    parser.add_argument("--fp-overrides", nargs="*", default=[], help="more Hydra overrides of both stages")
    parser.add_argument("--fp-pretrain-frames", type=int, default=4096)
    parser.add_argument("--fp-timeout", type=float, default=420.0, help="seconds; 0 skips the stage")
    parser.add_argument("--out", default=None, help="the JSON's path (default: printed only)")
    args = parser.parse_args()
    torch.set_num_threads(1)

    from snakerl.machine import fingerprint

    from importlib.metadata import version

    report = {"device": args.device, "device_name": device_name(args.device), "machine": fingerprint(),
              "packages": {name: version(name) for name in ("mujoco-warp", "warp-lang")},
              "command": " ".join(sys.argv), "throughput": []}
    for n in args.sizes:
        for backend in ("warp", "mujoco") if args.mujoco else ("warp",):
            row = throughput(backend, args.device, n, args.steps, args.warmup, args.threads)
            print(json.dumps(row), flush=True)
            report["throughput"].append(row)
    if args.fp_timeout > 0:
        report["fictitious_play"] = fictitious_play_stage(args.device, args.fp_budget, args.fp_overrides,
                                                          args.fp_pretrain_frames, args.fp_timeout)
    text = json.dumps(report, indent=1, default=str)
    print(text)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
