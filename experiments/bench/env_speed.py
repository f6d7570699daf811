"""Throughput of SnakeEnv against raw MuJoCo stepping, of training against collecting, of evaluation against
stepping; prints one JSON object as its last line.

The full env step (CPG, pneumatics, physics, sensors, task rules, reward, TensorDict plumbing with the env's own
``step_mdp``, the precomputed one collectors use through ``step_and_maybe_reset``) runs the train scenario
with a balanced open-loop CPG action while the torques it hands to ``BatchPhysics.step`` are recorded with
their start states and obstacles; the same torques are then replayed through a fresh
``BatchPhysics.step`` from those states, so ``ratio_env_to_raw`` is the share of the time the env spends
stepping physics. The headline figures pair each env step with the replay of its own physics call right after
it and take the median over the pairs, so that other processes' load (the machine is shared) hits both sides of a
pair; the older figures, best of ``--repeats`` blocks of ``--steps`` steps and then the block's replay, are kept
under ``block``. ``thread_scaling_2`` stays the best-of-blocks figure (``thread_scaling_2_paired`` pairs each
recorded 32-snake call on 1 and on 2 threads, which a loaded machine biases towards 1).

``train_to_env_ratio``: env steps/s of a short PPOC training run of C1 (free scenario, the paper's batch
settings: ``budget=paper`` num_envs and frames_per_batch, ``algo`` epochs and minibatch size; one Collector
per timing, as a training segment builds one, then ``batch_metrics`` and ``Learner.update`` per batch) over the
env steps/s of the same collector, policy, envs and threads with no learning: per batch of the learning runs,
collecting time over collecting + learning time (median); ``block_ratio`` compares whole runs with and without
learning instead.

``eval_to_env_ratio``: env steps/s of ``snakerl.evaluation.runner.run_tests`` (the contact-aware controller,
untrained, deterministic, test scenario; env construction included) over the rate of stepping the same env batch
with a fixed action for as many steps: the median over three evaluation/stepping pairs (``block_ratio``: best
evaluation over best stepping).

``randomize`` (with ``--randomize``): env steps/s of the train scenario with domain randomisation on
(``train_randomized``, env.randomize's ranges) and off, ``--num-envs``' largest batch on ``--threads`` threads; each
step of one env is paired with a step of the other right after it, and ``ratio_on_to_off`` is the median over the
pairs of the off step's time over the on step's (1: no cost).

    python experiments/bench/env_speed.py [--num-envs 1 8 32] [--steps 100] [--threads 1] [--train-batches 2]
    python experiments/bench/env_speed.py --randomize --skip env train eval --num-envs 32
    python experiments/bench/env_speed.py --skip train eval --num-envs 32 --override env.robot.n_links=10
"""

from __future__ import annotations

import argparse
import json
import os
import time


os.environ.setdefault("RERUN_ANALYTICS", "0")

import numpy as np
import torch

import snakerl
from snakerl import make_env
from snakerl.machine import fingerprint
from snakerl.robot.batch import BatchPhysics, record_physics_calls
from snakerl.config import Config

TARGETS = {"ratio_env_to_raw": 0.9, "realtime_per_core": 200.0, "thread_scaling_2": 1.8, "train_to_env_ratio": 0.7,
           "eval_to_env_ratio": 0.9}


def env_config(threads: int, scenario: str = "train", *overrides: str):
    return full_config(threads, scenario, *overrides).env


def full_config(threads: int, scenario: str = "train", *overrides: str):
    return snakerl.compose([f"env={scenario}", f"env.num_threads={threads}", "budget=paper", *overrides])


def time_env(env, steps: int, cpu: list | None = None) -> tuple[float, list[tuple[np.ndarray, np.ndarray, np.ndarray]]]:
    """Seconds for ``steps`` env steps, and the (start state, obstacles, torque) of each physics call; the
    process's CPU seconds are appended to ``cpu``."""
    calls = record_physics_calls(env)
    td = env.reset()
    action = torch.tensor([[0.5] * env.n + [0.5]] * env.num_envs)
    start, start_cpu = time.perf_counter(), time.process_time()
    for _ in range(steps):
        td["action"] = action
        td = env.step_mdp(env.step(td))
    elapsed = time.perf_counter() - start
    if cpu is not None:
        cpu.append(time.process_time() - start_cpu)
    del env.physics.step
    return elapsed, calls


def time_raw(physics: BatchPhysics, calls, cpu: list | None = None) -> float:
    start, start_cpu = time.perf_counter(), time.process_time()
    for state, obstacles, torque in calls:
        physics.state = state
        physics.obstacles[:] = obstacles
        physics.step(torque)
    if cpu is not None:
        cpu.append(time.process_time() - start_cpu)
    return time.perf_counter() - start


def time_paired(env, physics: BatchPhysics, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Seconds of each of ``steps`` env steps and of replaying that step's physics call right after it.

    Pairing each env step with its raw twin a few milliseconds later makes the ratio robust to the load of other
    processes on a shared machine: a burst of load slows both members of a pair, and the median over pairs
    ignores the pairs it hit unevenly."""
    calls = record_physics_calls(env)
    td = env.reset()
    action = torch.tensor([[0.5] * env.n + [0.5]] * env.num_envs)
    env_t, raw_t = np.empty(steps), np.empty(steps)
    for i in range(steps):
        td["action"] = action
        start = time.perf_counter()
        td = env.step_mdp(env.step(td))
        env_t[i] = time.perf_counter() - start
        raw_t[i] = time_raw(physics, calls[-1:])
    del env.physics.step
    return env_t, raw_t


def time_randomized(threads: int, num_envs: int, steps: int, warmup: int, overrides: list[str]) -> dict:
    """Env steps/s with randomisation off and on, each on-step paired with an off-step right after it."""
    envs = [make_env(env_config(threads, scenario, *overrides), num_envs=num_envs, seed=0)
            for scenario in ("train", "train_randomized")]
    tds = [env.reset() for env in envs]
    action = torch.tensor([[0.5] * envs[0].n + [0.5]] * num_envs)
    times = np.empty((2, steps))
    for i in range(-warmup, steps):
        for j in (1, 0):
            tds[j]["action"] = action
            start = time.perf_counter()
            tds[j] = envs[j].step_mdp(envs[j].step(tds[j]))
            if i >= 0:
                times[j, i] = time.perf_counter() - start
    return {"ratio_on_to_off": round(float(np.median(times[0] / times[1])), 3),
            "off_steps_per_s": round(num_envs / float(np.median(times[0])), 1),
            "on_steps_per_s": round(num_envs / float(np.median(times[1])), 1),
            "num_envs": num_envs, "steps": steps, "threads": threads}


def time_training(threads: int, batches: int, repeats: int, overrides: list[str]) -> dict:
    """Env steps/s of collecting only and of collecting + learning (C1, PPOC), same collector set-up."""
    from snakerl.controllers import build_controller
    from snakerl.training.collectors import make_collector
    from snakerl.training.learners import make_learner
    from snakerl.training.loop import batch_metrics

    cfg: Config = full_config(threads, "free", "controller=ppoc_cpg", *overrides)
    budget, env_cfg = cfg.budget, cfg.env
    torch.manual_seed(0)
    controller = build_controller(cfg.controller, env_cfg)
    learner = make_learner(controller, "C1", cfg.algo.ppo)
    env = make_env(env_cfg, num_envs=budget.num_envs, seed=0, policy=controller.policy)

    shares = []  # per batch of a learning run: collecting time / (collecting + metrics + learning time)

    def run(learn: bool, n_batches: int) -> float:
        collector = make_collector(None, env, controller.policy, budget.frames_per_batch,
                                   n_batches * budget.frames_per_batch, 0)
        start = mark = time.perf_counter()
        for batch in collector:
            collected = time.perf_counter()
            batch_metrics(batch, env_cfg.episode_steps, env_cfg.control_dt)
            if learn:
                learner.update(batch)
                now = time.perf_counter()
                shares.append((collected - mark) / (now - mark))
            mark = time.perf_counter()
        elapsed = time.perf_counter() - start
        collector.shutdown()
        return elapsed

    run(True, 1)  # warm-up (first optimiser step, lazy buffers)
    shares.clear()
    collect, train = [], []
    for _ in range(repeats):
        collect.append(run(False, batches))
        train.append(run(True, batches))
    frames = batches * budget.frames_per_batch
    collect_rate, train_rate = frames / min(collect), frames / min(train)
    return {"ratio": round(float(np.median(shares)), 3),  # paired: collecting vs collecting + learning, per batch
            "collect_steps_per_s": round(collect_rate, 1), "train_steps_per_s": round(train_rate, 1),
            "block_ratio": round(train_rate / collect_rate, 3), "num_envs": budget.num_envs,
            "frames_per_batch": budget.frames_per_batch, "epochs": cfg.algo.ppo.epochs,
            "minibatch_size": cfg.algo.ppo.minibatch_size, "batches": batches, "threads": threads}


def time_evaluation(threads: int, tests: int, max_steps: int, repeats: int, overrides: list[str]) -> dict:
    """Env steps/s of run_tests (evaluation's test loop) and of plain stepping of the same batch."""
    from dataclasses import replace

    from snakerl.evaluation.runner import run_tests
    from snakerl.controllers import build_controller

    cfg: Config = full_config(threads, "test", *overrides)
    torch.manual_seed(0)
    policy = build_controller(cfg.controller, cfg.env).policy
    env = make_env(replace(cfg.env, episode_steps=max_steps + 1), num_envs=tests, seed=0)
    evals, plain = [], []
    for _ in range(repeats):  # pairs: one evaluation, then plain stepping for as many steps
        start = time.perf_counter()
        out = run_tests(cfg.env, policy, tests, max_steps, 0)
        evals.append(time.perf_counter() - start)
        steps = int(round(out["duration_s"].max() / out["dt"]))
        plain.append(time_env(env, steps)[0])
    eval_rate, env_rate = tests * steps / min(evals), tests * steps / min(plain)
    return {"ratio": round(float(np.median(np.array(plain) / np.array(evals))), 3),  # median over the pairs
            "eval_steps_per_s": round(eval_rate, 1), "env_steps_per_s": round(env_rate, 1),
            "block_ratio": round(eval_rate / env_rate, 3), "tests": tests, "steps": steps, "threads": threads}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-envs", type=int, nargs="+", default=[1, 8, 32])
    parser.add_argument("--steps", type=int, default=100, help="control steps per timing")
    parser.add_argument("--warmup", type=int, default=20, help="untimed control steps first")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1, help="MuJoCo rollout threads (torch always uses 1)")
    parser.add_argument("--train-threads", type=int, default=2,
                        help="MuJoCo threads of the training and evaluation timings (the configs' num_threads)")
    parser.add_argument("--train-batches", type=int, default=2, help="batches per training/collecting timing")
    parser.add_argument("--eval-tests", type=int, default=32)
    parser.add_argument("--eval-steps", type=int, default=200)
    parser.add_argument("--skip", nargs="*", default=[], choices=["env", "train", "eval"])
    parser.add_argument("--randomize", action="store_true", help="also time the env with env.randomize on vs off")
    parser.add_argument("--override", nargs="*", default=[], metavar="KEY=VALUE",
                        help="config overrides for every timing, e.g. env.robot.n_links=10")
    args = parser.parse_args()
    torch.set_num_threads(1)

    cfg = env_config(args.threads, "train", *args.override)
    control_dt = cfg.control_dt
    largest = max(args.num_envs)
    results, scaling = {}, {}
    load_start = os.getloadavg()[0]
    for n in args.num_envs if "env" not in args.skip else []:
        env = make_env(cfg, num_envs=n, seed=0)
        physics = BatchPhysics(env.snake, n, args.threads)
        time_raw(physics, time_env(env, args.warmup)[1])
        env_times, raw_times, env_cpu, raw_cpu = [], [], [], []
        for _ in range(args.repeats):
            elapsed, calls = time_env(env, args.steps, env_cpu)
            env_times.append(elapsed)
            raw_times.append(time_raw(physics, calls, raw_cpu))
        env_t, raw_t = time_paired(env, physics, args.repeats * args.steps)
        if n == largest:
            snake, largest_calls = env.snake, calls
        env_rate, raw_rate = n * args.steps / min(env_times), n * args.steps / min(raw_times)
        paired_env_rate = n / float(np.median(env_t))
        results[n] = {"env_steps_per_s": round(paired_env_rate, 1),
                      "raw_steps_per_s": round(n / float(np.median(raw_t)), 1),
                      "ratio": round(float(np.median(raw_t / env_t)), 3),
                      "realtime_per_core": round(paired_env_rate * control_dt / args.threads, 1),
                      # the earlier method: best of --repeats blocks of --steps env steps, then the block's replay
                      "block": {"env_steps_per_s": round(env_rate, 1), "raw_steps_per_s": round(raw_rate, 1),
                                "ratio": round(env_rate / raw_rate, 3),
                                "cpu_ratio": round(min(raw_cpu) / min(env_cpu), 3),
                                "realtime_per_core": round(env_rate * control_dt / args.threads, 1)}}
        print(f"num_envs {n}: {results[n]}", flush=True)

    block_scaling = {}
    for threads in (1, 2) if results else ():
        physics = BatchPhysics(snake, largest, threads)
        time_raw(physics, largest_calls[: args.warmup])
        block_scaling[threads] = min(time_raw(physics, largest_calls) for _ in range(args.repeats))
        scaling[threads] = physics
    if scaling:  # paired: each call replayed on 1 and on 2 threads back to back, median of the per-call ratios
        pairs = [time_raw(scaling[1], [c]) / time_raw(scaling[2], [c]) for _ in range(args.repeats) for c in largest_calls]
        scaling = {"paired": float(np.median(pairs)), "block": block_scaling[1] / block_scaling[2]}
    training = evaluation = randomized = None
    if args.randomize:
        randomized = time_randomized(args.threads, largest, args.repeats * args.steps, args.warmup, args.override)
        print(f"randomize: {randomized}", flush=True)
    if "train" not in args.skip:
        training = time_training(args.train_threads, args.train_batches, 2, args.override)
        print(f"training: {training}", flush=True)
    if "eval" not in args.skip:
        evaluation = time_evaluation(args.train_threads, args.eval_tests, args.eval_steps, 3, args.override)
        print(f"evaluation: {evaluation}", flush=True)
    summary = {
        "ratio_env_to_raw": results[largest]["ratio"] if results else None,
        "realtime_per_core": results[largest]["realtime_per_core"] if results else None,
        # best of blocks: a 2-thread call needs both cores at once, which a loaded machine rarely gives one call
        "thread_scaling_2": round(scaling["block"], 3) if scaling else None,
        "thread_scaling_2_paired": round(scaling["paired"], 3) if scaling else None,
        "train_to_env_ratio": training and training["ratio"],
        "eval_to_env_ratio": evaluation and evaluation["ratio"],
        "training": training,
        "evaluation": evaluation,
        "randomize": randomized,
        "num_envs": {str(n): r for n, r in results.items()},
        "threads": args.threads,
        "steps": args.steps,
        "overrides": args.override,
        "cpu_count": os.cpu_count(),
        "machine": fingerprint(),  # MuJoCo's speed differs from one CPU model to the next
        "load_avg_1min": round(os.getloadavg()[0], 2),  # other work on the machine skews every figure
        "load_avg_1min_at_start": round(load_start, 2),
        "targets": TARGETS,
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
