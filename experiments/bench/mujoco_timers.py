"""Where MuJoCo's own time goes in a snake's physics step: MuJoCo's internal timers (``MjData.timer``) over
the rollouts of a batch of snakes stepping the train scenario with a balanced open-loop CPG action.

    python experiments/bench/mujoco_timers.py [--num-envs 8] [--steps 100]

Prints one line per timer with microseconds per ``mj_step`` and its share of the step, then one JSON object. It
answers what the env cannot change: at 32 snakes the rollout is ~90% of an env step (``env_speed.py``), so
``realtime_per_core`` is bounded by these figures.
"""

from __future__ import annotations

import argparse
import json
import sys
import time


import mujoco
import torch

from snakerl import make_env


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-envs", type=int, default=8)
    parser.add_argument("--steps", type=int, default=100, help="env control steps timed (after 30 of warm-up)")
    args = parser.parse_args(argv)
    env = make_env("train", overrides=["env.num_threads=1"], num_envs=args.num_envs, seed=0)
    action = torch.tensor([[0.5] * env.n + [0.5]] * env.num_envs)
    td = env.reset()

    def run(steps: int):
        nonlocal td
        for _ in range(steps):
            td["action"] = action
            td = env.step_mdp(env.step(td))

    run(30)
    data = env.physics.datas[0]
    for timer in data.timer:
        timer.duration, timer.number = 0.0, 0
    start = time.perf_counter()
    run(args.steps)
    wall = time.perf_counter() - start
    steps = data.timer[int(mujoco.mjtTimer.mjTIMER_STEP)].number
    step_us = 1e6 * data.timer[int(mujoco.mjtTimer.mjTIMER_STEP)].duration / steps
    rows = {}
    for name, index in mujoco.mjtTimer.__members__.items():
        if name == "mjNTIMER" or not data.timer[int(index)].number:
            continue
        us = 1e6 * data.timer[int(index)].duration / steps
        share = us / step_us
        rows[name.removeprefix("mjTIMER_").lower()] = {"us_per_step": round(us, 2), "share": round(share, 3)}
        print(f"{name:26s} {us:8.2f} us/step  {share:6.1%}")
    print(json.dumps({"mj_steps": steps, "env_wall_s": round(wall, 3), "mj_step_us": round(step_us, 2),
                      "env_us_per_mj_step": round(1e6 * wall / steps, 2), "timers": rows,
                      "num_envs": args.num_envs, "solver_iterations_last": int(data.solver_niter[0])}))


if __name__ == "__main__":
    main(sys.argv[1:])
