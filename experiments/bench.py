"""Throughput of SnakeEnv against raw MuJoCo stepping of the same model; prints one JSON object as its last line.

The full env step (CPG, pneumatics, physics, sensors, task rules, reward, TensorDict plumbing with step_mdp) runs
the train scenario with a balanced open-loop CPG action while the torques it hands to ``BatchPhysics.step`` are
recorded with their start states and obstacles; the same torques are then replayed through a fresh
``BatchPhysics.step`` from those states, so ``ratio_env_to_raw`` is the share of the time the env spends
stepping physics. Each figure is the best of ``--repeats`` timings (the machine may be shared).

    python experiments/bench.py [--num-envs 1 8 32] [--steps 100] [--threads 1]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

os.environ.setdefault("RERUN_ANALYTICS", "0")

import numpy as np
import torch
from hydra import compose, initialize_config_dir
from torchrl.envs.utils import step_mdp

import snakerl.config  # noqa: F401  registers the schemas
from snakerl import make_env
from snakerl.robot.batch import BatchPhysics

CONFIG_DIR = str(Path(__file__).resolve().parent.parent / "configs")
TARGETS = {"ratio_env_to_raw": 0.9, "realtime_per_core": 200.0, "thread_scaling_2": 1.8}


def env_config(threads: int):
    with initialize_config_dir(version_base="1.3", config_dir=CONFIG_DIR):
        return compose(config_name="config", overrides=["env=train", f"env.num_threads={threads}"]).env


def time_env(env, steps: int) -> tuple[float, list[tuple[np.ndarray, np.ndarray, np.ndarray]]]:
    """Seconds for ``steps`` env steps, and the (start state, obstacles, torque) of each physics call."""
    calls = []
    step = env.physics.step

    def recording(torque):
        calls.append((env.physics.state, env.physics.obstacles.copy(), torque))  # step replaces state, no copy
        return step(torque)

    env.physics.step = recording
    td = env.reset()
    action = torch.tensor([[0.5] * env.n + [0.5]] * env.num_envs)
    start = time.perf_counter()
    for _ in range(steps):
        td["action"] = action
        td = step_mdp(env.step(td))
    elapsed = time.perf_counter() - start
    del env.physics.step
    return elapsed, calls


def time_raw(physics: BatchPhysics, calls) -> float:
    start = time.perf_counter()
    for state, obstacles, torque in calls:
        physics.state = state
        physics.obstacles[:] = obstacles
        physics.step(torque)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-envs", type=int, nargs="+", default=[1, 8, 32])
    parser.add_argument("--steps", type=int, default=100, help="control steps per timing")
    parser.add_argument("--warmup", type=int, default=20, help="untimed control steps first")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1, help="MuJoCo rollout threads (torch always uses 1)")
    args = parser.parse_args()
    torch.set_num_threads(1)

    cfg = env_config(args.threads)
    control_dt = cfg.control_dt
    largest = max(args.num_envs)
    results = {}
    for n in args.num_envs:
        env = make_env(cfg, num_envs=n, seed=0)
        physics = BatchPhysics(env.snake, n, args.threads)
        time_raw(physics, time_env(env, args.warmup)[1])
        env_times, raw_times = [], []
        for _ in range(args.repeats):
            elapsed, calls = time_env(env, args.steps)
            env_times.append(elapsed)
            raw_times.append(time_raw(physics, calls))
        if n == largest:
            snake, largest_calls = env.snake, calls
        env_rate, raw_rate = n * args.steps / min(env_times), n * args.steps / min(raw_times)
        results[n] = {"env_steps_per_s": round(env_rate, 1), "raw_steps_per_s": round(raw_rate, 1),
                      "ratio": round(env_rate / raw_rate, 3),
                      "realtime_per_core": round(env_rate * control_dt / args.threads, 1)}
        print(f"num_envs {n}: {results[n]}", flush=True)

    scaling = {}
    for threads in (1, 2):
        physics = BatchPhysics(snake, largest, threads)
        time_raw(physics, largest_calls[: args.warmup])
        scaling[threads] = min(time_raw(physics, largest_calls) for _ in range(args.repeats))
    summary = {
        "ratio_env_to_raw": results[largest]["ratio"],
        "realtime_per_core": results[largest]["realtime_per_core"],
        "thread_scaling_2": round(scaling[1] / scaling[2], 3),
        "num_envs": {str(n): r for n, r in results.items()},
        "threads": args.threads,
        "steps": args.steps,
        "cpu_count": os.cpu_count(),
        "load_avg_1min": round(os.getloadavg()[0], 2),  # other work on the machine skews every figure
        "targets": TARGETS,
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
