"""Collection throughput of pretraining with collector=local against collector=ray with 1 and 2 workers.

Each case runs the pretrain stage's collector and C1's PPOC learner in this process for ``--iterations``
batches of ``--frames-per-batch`` frames from ``--num-envs`` snakes in total (split evenly over the Ray
workers), and times collection (``next(collector)``, for Ray: weight sync, remote stepping, gathering) apart
from learning (``learner.update``) and from start-up (building the collector, for Ray: ray.init and the
actors). The cases run ``--repeats`` rounds, each case keeping its best round (the machine may be shared).
Prints one JSON object as its last line and writes it to ``--out``.

    python experiments/bench/ray_collection.py [--num-envs 8] [--frames-per-batch 2048] [--iterations 8] [--repeats 2]
                                    [--out results/bench/ray.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("RERUN_ANALYTICS", "0")

import torch

import snakerl
from snakerl import make_env
from snakerl.controllers import build_controller
from snakerl.training.collectors import make_collector, shutdown_ray_pool
from snakerl.training.learners import make_learner

CASES = {"local": ["collector=local"], "local_1_thread": ["collector=local", "env.num_threads=1"],
         "ray_1_worker": ["collector=ray", "collector.workers=1"],
         "ray_2_workers": ["collector=ray", "collector.workers=2"]}


def case(name: str, overrides: list[str], args) -> dict:
    cfg = snakerl.compose(["env=free", "controller=ppoc_cpg", f"budget.num_envs={args.num_envs}",
                           f"budget.frames_per_batch={args.frames_per_batch}", f"collector.num_cpus={os.cpu_count()}",
                           *overrides])
    torch.manual_seed(0)
    controller = build_controller(cfg.controller, cfg.env)
    learner = make_learner(controller, "C1", cfg.algo.ppo)
    env = make_env(cfg.env, cfg.budget.num_envs, 0, policy=controller.policy)
    fpb = cfg.budget.frames_per_batch
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    collector = make_collector(cfg.collector, env, controller.policy, fpb, args.iterations * fpb, 0)
    it = iter(collector)
    collect, learn = [], []
    t = time.perf_counter()
    for _ in range(args.iterations):
        batch = next(it)
        t1 = time.perf_counter()
        learner.update(batch)
        t2 = time.perf_counter()
        collect.append(t1 - t)
        learn.append(t2 - t1)
        t = t2
    wall = time.perf_counter() - t0
    collector.shutdown()
    shutdown_ray_pool(ray_too=True)  # the next case starts its own Ray instance
    steady = collect[1:]  # the first batch of a Ray pool also waits for its actors to build their envs
    return {"collector": name, "workers": cfg.collector.workers if cfg.collector.name == "ray" else 0,
            "num_envs": args.num_envs, "frames_per_batch": fpb, "iterations": args.iterations,
            "collect_steps_per_s": round(fpb * len(steady) / sum(steady), 1),
            "first_batch_s": round(collect[0], 2), "learn_s_per_iteration": round(sum(learn) / len(learn), 3),
            "train_steps_per_s": round(fpb * len(steady) / (sum(steady) + sum(learn[1:])), 1),
            "wall_s_with_startup": round(wall, 1), "load_avg_1min_before": round(load0, 2),
            "load_avg_1min_after": round(os.getloadavg()[0], 2)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-envs", type=int, default=8)
    parser.add_argument("--frames-per-batch", type=int, default=2048)
    parser.add_argument("--iterations", type=int, default=8)
    parser.add_argument("--cases", nargs="+", default=["local", "ray_1_worker", "ray_2_workers"],
                        choices=list(CASES))
    parser.add_argument("--repeats", type=int, default=2, help="rounds over the cases; each case keeps its best")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    rounds = [[case(name, CASES[name], args) for name in args.cases] for _ in range(args.repeats)]
    results = [max(runs, key=lambda r: r["collect_steps_per_s"]) for runs in zip(*rounds)]
    for best, runs in zip(results, zip(*rounds)):
        best["collect_steps_per_s_all_rounds"] = [r["collect_steps_per_s"] for r in runs]
    summary = {"command": " ".join(["python", *sys.argv]), "cpu_count": os.cpu_count(), "cases": results}
    local = next((r for r in results if r["collector"] == "local"), None)
    if local:
        summary["collect_speedup_vs_local"] = {r["collector"]: round(r["collect_steps_per_s"] /
                                                                     local["collect_steps_per_s"], 2)
                                               for r in results}
    text = json.dumps(summary)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(summary, indent=2) + "\n")
    print(text)


if __name__ == "__main__":
    main()
