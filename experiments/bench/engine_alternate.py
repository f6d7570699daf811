"""Stepping speed of two MuJoCo versions in short alternating blocks: one worker process per interpreter (one venv
per version), each holding the same env (train scenario, balanced open-loop CPG action, as experiments/bench/env_speed.py
times it), told in turn to time ``--block`` env steps, each followed by the replay of its own physics call on a
fresh ``BatchPhysics`` (env_speed.py's paired measurement). Rounds alternate the order (A B, B A, ...), so that a
round's two blocks lie within a second of each other and a drift in the other processes' load hits both; the
ratio B / A of each round's median env and raw step time is the figure, its median over ``--rounds`` rounds
the summary (with the 2.5-97.5 percentiles of the rounds).

    python experiments/bench/engine_alternate.py .venv40/bin/python .venv41/bin/python \
        --out results/bench/engine/alternate.json
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("RERUN_ANALYTICS", "0")

import numpy as np

ROOT = Path(__file__).resolve().parent.parent.parent


def worker(num_envs: int, threads: int, block: int, warmup: int) -> None:
    import mujoco
    import torch
    from snakerl import make_env
    from snakerl.machine import fingerprint
    from snakerl.robot.batch import BatchPhysics, record_physics_calls

    torch.set_num_threads(1)
    env = make_env("train", num_envs=num_envs, seed=0, overrides=[f"env.num_threads={threads}"])
    physics = BatchPhysics(env.snake, num_envs, threads)
    calls = record_physics_calls(env)
    action = torch.tensor([[0.5] * env.n + [0.5]] * num_envs)
    td = env.reset()
    done = 0

    def one_step():
        nonlocal td, done
        if done and done % 500 == 0:  # a fresh episode now and then, untimed
            td = env.reset()
        td["action"] = action
        start = time.perf_counter()
        td = env.step_mdp(env.step(td))
        t_env = time.perf_counter() - start
        state, obstacles, torque = calls.pop()
        start = time.perf_counter()
        physics.state = state
        physics.obstacles[:] = obstacles
        physics.step(torque)
        done += 1
        return t_env, time.perf_counter() - start

    for _ in range(warmup):
        one_step()
    print(json.dumps({"mujoco": mujoco.__version__, "machine": fingerprint()}), flush=True)
    for line in sys.stdin:
        if line.strip() != "go":
            break
        times = np.array([one_step() for _ in range(block)])
        print(json.dumps({"env_s": float(np.median(times[:, 0])), "raw_s": float(np.median(times[:, 1]))}),
              flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("python_a", nargs="?")
    parser.add_argument("python_b", nargs="?")
    parser.add_argument("--num-envs", type=int, default=32)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--block", type=int, default=10, help="env steps per block")
    parser.add_argument("--rounds", type=int, default=60)
    parser.add_argument("--warmup", type=int, default=20)
    parser.add_argument("--out")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(args.num_envs, args.threads, args.block, args.warmup)
        return
    if not (args.python_a and args.python_b):
        parser.error("two interpreters are needed")
    cmd = ["experiments/bench/engine_alternate.py", "--worker", "--num-envs", str(args.num_envs), "--threads",
           str(args.threads), "--block", str(args.block), "--warmup", str(args.warmup)]
    procs, info = {}, {}
    for p in (args.python_a, args.python_b):  # one at a time: each warms up alone
        procs[p] = subprocess.Popen([p, *cmd], cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        info[p] = json.loads(procs[p].stdout.readline())

    def block(p):
        procs[p].stdin.write("go\n")
        procs[p].stdin.flush()
        return json.loads(procs[p].stdout.readline())

    load_start = os.getloadavg()[0]
    rounds = []
    for i in range(args.rounds):
        order = (args.python_a, args.python_b) if i % 2 == 0 else (args.python_b, args.python_a)
        res = {p: block(p) for p in order}
        a, b = res[args.python_a], res[args.python_b]
        rounds.append({"env_s": [a["env_s"], b["env_s"]], "raw_s": [a["raw_s"], b["raw_s"]],
                       "ratio_env_steps": a["env_s"] / b["env_s"], "ratio_raw_steps": a["raw_s"] / b["raw_s"]})
    for p in procs.values():
        p.stdin.close()
        p.wait()
    va, vb = info[args.python_a]["mujoco"], info[args.python_b]["mujoco"]
    summary = {}
    for key in ("ratio_env_steps", "ratio_raw_steps"):
        x = np.array([r[key] for r in rounds])
        summary[key] = {"median": round(float(np.median(x)), 3),
                        "p2.5_p97.5": [round(float(v), 3) for v in np.percentile(x, [2.5, 97.5])],
                        "share_above_1": round(float((x > 1).mean()), 3)}
    for i, key in enumerate(("a", "b")):
        summary[f"median_env_steps_per_s_{key}"] = round(args.num_envs / float(np.median([r["env_s"][i] for r in rounds])), 1)
        summary[f"median_raw_steps_per_s_{key}"] = round(args.num_envs / float(np.median([r["raw_s"][i] for r in rounds])), 1)
    result = {"what": f"mujoco {vb} / {va} steps/s, train scenario, {args.num_envs} snakes, {args.threads} thread(s),"
                      f" {args.rounds} alternating rounds of {args.block} env steps (+ their physics replays)",
              "command": " ".join(["python", *sys.argv]), "mujoco": {"a": va, "b": vb},
              "machine": {"a": info[args.python_a]["machine"], "b": info[args.python_b]["machine"],
                          "cpu_count": os.cpu_count()},
              "load_avg_1min": [round(load_start, 2), round(os.getloadavg()[0], 2)],
              "summary": summary, "rounds": rounds}
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps({k: result[k] for k in ("what", "load_avg_1min", "summary")}, indent=1))


if __name__ == "__main__":
    main()
