"""Latency of one control step on one core: the eager policy, its exported ``.pt2`` and its ONNX file in
onnxruntime, and the CPG window the robot integrates beside it (one control_dt of Matsuoka steps at
physics_dt), for one snake.

    python experiments/bench/export_latency.py [--run-dir results/paper/seed0] [--stage fictitious_play]
        [--steps 5000] [--out results/bench/export_latency.json]

The process is pinned to one CPU (``--cpu``, default the first it may use), torch runs one thread and
onnxruntime one intra-op thread. The inputs are the observations of a seeded test task driven by the eager
policy (``--rollout`` steps, cycled). Each backend runs alone in blocks (run in turn, ``--blocks`` rounds, so that
another process's load hits all of them alike; interleaving them call by call made each evict the others'
caches and tripled onnxruntime's time), every call timed with ``time.perf_counter_ns``. In the ONNX blocks each
call is followed by the CPG window on its action, what a robot without torch runs every control_dt:
``robot_step`` is the two together. ``max_abs_action_diff_vs_eager``: each backend's actions on every recorded
input against the eager policy's. Prints a table and writes one JSON object (``--out``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

import snakerl
from snakerl.cpg import MatsuokaCPG
from snakerl.evaluation.runner import stage_setup
from snakerl.export import export_policy, load_pt2, stage_source
from snakerl.machine import fingerprint
from snakerl.runtime import OnnxController

TARGET_P99_US = 1000.0


def observations(policy, env_cfg, steps: int) -> list[dict[str, torch.Tensor]]:
    """The policy's inputs on ``steps`` steps of seeded test task 0, driven by the policy itself."""
    env = snakerl.make_env(env_cfg, num_envs=1, seed=0, policy=policy)
    td, out = env.reset(), []
    with torch.no_grad():
        for _ in range(steps):
            out.append({key: td.get(key).clone() for key in policy.in_keys})
            td = env.step_mdp(env.step(policy(td)))
    return out


def percentiles(ns: list[int]) -> dict:
    us = np.asarray(ns) / 1e3
    return {"p50_us": round(float(np.percentile(us, 50)), 2), "p99_us": round(float(np.percentile(us, 99)), 2),
            "mean_us": round(float(us.mean()), 2), "max_us": round(float(us.max()), 2), "calls": len(us)}


def backends(policy, env_cfg, stage_dir: Path, row: str, tmp: Path, aoti: bool) -> tuple[dict, dict, float | None]:
    """One control step of each backend, by name (eager and ``.pt2`` take tensors, onnx numpy arrays), the
    exported metadata and AOTInductor's compile time (None without ``aoti``)."""
    paths = {fmt: tmp / f"policy.{fmt}" for fmt in ("onnx", "pt2")}
    metadata = export_policy(policy, env_cfg, paths, stage_source(stage_dir, row))
    program = load_pt2(paths["pt2"])[0]
    onnx = OnnxController(paths["onnx"], threads=1)

    def on_tensors(module):
        return lambda obs: module(*obs.values())[0]

    steps = {"eager": lambda obs: policy(TensorDict(obs, batch_size=[1])).get("action"),
             "pt2": on_tensors(program.module()), "onnx": lambda feed: onnx.run(feed)[0]}
    compile_s = None
    if aoti:
        start = time.perf_counter()
        package = torch._inductor.aoti_compile_and_package(program, package_path=str(tmp / "aoti.pt2"))
        compile_s = round(time.perf_counter() - start, 1)
        steps["aoti"] = on_tensors(torch._inductor.aoti_load_package(package))
    return steps, metadata, compile_s


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run-dir", default="results/paper/seed0")
    parser.add_argument("--stage", default="fictitious_play")
    parser.add_argument("--steps", type=int, default=5000, help="timed calls per backend, over the blocks")
    parser.add_argument("--warmup", type=int, default=100, help="untimed calls at the start of each block")
    parser.add_argument("--blocks", type=int, default=10, help="rounds of one block per backend")
    parser.add_argument("--rollout", type=int, default=300, help="recorded observations, cycled")
    parser.add_argument("--cpu", type=int, default=None, help="the CPU to pin to (default: the first allowed)")
    parser.add_argument("--out", default=None, help="JSON file to write")
    parser.add_argument("--aoti", action="store_true", help="also the .pt2 compiled by AOTInductor (minutes)")
    args = parser.parse_args(argv)
    cpu = min(os.sched_getaffinity(0)) if args.cpu is None else args.cpu
    os.sched_setaffinity(0, {cpu})
    torch.set_num_threads(1)
    stage_dir = Path(args.run_dir) / args.stage
    policy, env_cfg, row = stage_setup(stage_dir)
    env_cfg = replace(env_cfg, num_threads=1)
    inputs = observations(policy, env_cfg, args.rollout)
    feeds = [{key: value.numpy() for key, value in obs.items()} for obs in inputs]
    cpg = MatsuokaCPG(env_cfg.cpg, env_cfg.robot.n_links)
    cpg_state = cpg.initial_state(1, torch.Generator().manual_seed(0)).numpy()
    n, substeps, dt = env_cfg.robot.n_links, env_cfg.substeps, env_cfg.physics_dt
    with tempfile.TemporaryDirectory() as tmp, torch.no_grad():
        steps, metadata, compile_s = backends(policy, env_cfg, stage_dir, row, Path(tmp), args.aoti)
        load_start = os.getloadavg()
        times: dict[str, list[int]] = {name: [] for name in (*steps, "cpg_window", "robot_step")}
        for block in range(args.blocks):  # each backend runs alone in its block, as it would on a robot
            for name, call in steps.items():
                robot = name == "onnx" and metadata["cpg"] is not None  # the robot's loop: the CPG window next
                for step in range(args.warmup + args.steps // args.blocks):
                    i = (block * args.steps + step) % len(inputs)
                    start = time.perf_counter_ns()
                    action = call(feeds[i] if name == "onnx" else inputs[i])
                    mid = time.perf_counter_ns()
                    if robot:
                        cpg_state, _ = cpg.rollout_numpy(cpg_state, action[:, :n].astype(np.float64),
                                                         action[:, n:].astype(np.float64), substeps, dt)
                    end = time.perf_counter_ns()
                    if step >= args.warmup:
                        times[name].append(mid - start)
                        if robot:
                            times["cpg_window"].append(end - mid)
                            times["robot_step"].append(end - start)
        eager = [steps["eager"](obs) for obs in inputs]
        agreement = {name: max(float(np.abs(np.asarray(call(feed if name == "onnx" else obs)) - want.numpy()).max())
                               for obs, feed, want in zip(inputs, feeds, eager)) for name, call in steps.items()}
    figures = {name: percentiles(ns) for name, ns in times.items() if ns}
    result = {"command": " ".join(["python", *sys.argv]), "run_dir": args.run_dir, "stage": args.stage, "row": row,
              "batch": 1, "cpu_pinned": cpu, "torch_threads": torch.get_num_threads(), "onnxruntime_threads": 1,
              "cpg_window": {"substeps": substeps, "physics_dt": dt} if metadata["cpg"] else None,
              "target_p99_us": TARGET_P99_US, "latency": figures, "aoti_compile_s": compile_s,
              "max_abs_action_diff_vs_eager": agreement,
              "meets_target": {name: f["p99_us"] <= TARGET_P99_US for name, f in figures.items()},
              "load_average": {"start": load_start, "end": os.getloadavg()}, "machine": fingerprint()}
    for name, f in figures.items():
        print(f"{name:12s} p50 {f['p50_us']:8.1f} us   p99 {f['p99_us']:8.1f} us   max {f['max_us']:9.1f} us")
    print(f"on {result['machine']['cpu']}, CPU {cpu}, load average {load_start[0]:.2f} -> {os.getloadavg()[0]:.2f}")
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result))


if __name__ == "__main__":
    main(sys.argv[1:])
