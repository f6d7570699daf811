"""Where an env step's time goes outside MuJoCo: wall-clock timers around each stage of ``SnakeEnv.step``
(train scenario, balanced open-loop CPG action, 1 MuJoCo thread), per control step, for each batch size.

    python experiments/bench/step_breakdown.py [--num-envs 8 32] [--steps 200]
    python experiments/bench/step_breakdown.py --no-physics --num-envs 1024 4096 16384 --steps 20 --draws 0

``--no-physics`` replaces the physics with a stub that returns zero readings (still snakes, no contact), to time
the host's part of a step at a GPU's batch sizes, where the C engine would take minutes: ``host_part`` is what the
warp backend leaves on the host (task rules, reward, observations, the TensorDict, EnvBase and ``step_mdp``),
beside ``window`` (CPG and pneumatics, which warp runs on the device).

Stages: ``physics`` (``BatchPhysics.step``, what ``env_speed.py`` replays as raw physics), ``window`` (CPG and
pneumatics), ``observe``, ``to_tensordict``, the rest of ``_step`` (task rules, reward, goal geometry),
``step_mdp`` and EnvBase's own wrapper. Also ``coupling_product_bit_mismatches``: of random CPG states, how many
give other bits when the CPG's tridiagonal coupling product ``y @ coupling`` (torch, MKL) is written as two numpy
products and a sum, the cheap form it would take; a non-zero count means that rewrite changes every trajectory.
Prints one JSON object as its last line.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict


from pathlib import Path

import numpy as np
import torch

from snakerl import make_env
from snakerl.machine import fingerprint

TIMED = {"physics": ("physics", "step"), "window": (None, "_window_torques"), "observe": (None, "_observe"),
         "to_tensordict": (None, "_to_tensordict"), "_step": (None, "_step")}


def breakdown(num_envs: int, steps: int, physics: bool = True) -> dict:
    """Milliseconds per control step of each stage, averaged over ``steps`` steps after 20 of warm-up."""
    env = make_env("train", overrides=["env.num_threads=1"], num_envs=num_envs, seed=0)
    if not physics:
        env.physics.step = still_snakes(env.physics, env.n)
    seconds = defaultdict(float)
    for label, (owner, name) in TIMED.items():
        obj = getattr(env, owner) if owner else env
        inner = getattr(obj, name)

        def timed(*args, _inner=inner, _label=label, **kwargs):
            start = time.perf_counter()
            out = _inner(*args, **kwargs)
            seconds[_label] += time.perf_counter() - start
            return out

        setattr(obj, name, timed)
    td = env.reset()
    action = torch.tensor([[0.5] * env.n + [0.5]] * num_envs)
    for i in range(20 + steps):
        if i == 20:
            seconds.clear()
            start = time.perf_counter()
        td["action"] = action
        out = env.step(td)
        t = time.perf_counter()
        td = env.step_mdp(out)
        seconds["step_mdp"] += time.perf_counter() - t
    total = time.perf_counter() - start
    ms = {k: 1e3 * v / steps for k, v in seconds.items()}
    ms["rest_of_step"] = ms["_step"] - sum(ms[k] for k in ("physics", "window", "observe", "to_tensordict"))
    ms["envbase_wrapper"] = 1e3 * total / steps - ms["_step"] - ms["step_mdp"]
    ms["total"] = 1e3 * total / steps
    del ms["_step"]
    ms["host_part"] = ms["total"] - ms["physics"] - ms["window"]
    return {k: round(v, 3) for k, v in ms.items()} | {"physics_share": round(ms["physics"] / ms["total"], 3)}


def still_snakes(physics, n: int):
    """A stand-in for ``physics.step``: every snake stays where it is and senses nothing."""
    N = physics.num_envs
    readings = (np.zeros((N, 4 * (n + 1))), np.zeros((N, 3)), np.zeros((N, n)))

    def step(torque, active=None):
        physics.diverged = np.zeros(N, dtype=bool)
        return tuple(r.copy() for r in readings)

    return step


def coupling_mismatches(draws: int) -> int:
    """Random states [N, 4, n] whose ``y @ coupling`` (torch) differs in any bit from the two-product numpy form."""
    env = make_env("train", overrides=["env.num_threads=1"], num_envs=1, seed=0)
    coupling = env.cpg.coupling.to(torch.float64)
    head, tail = np.diag(coupling.numpy(), 1), np.diag(coupling.numpy(), -1)
    rng = np.random.default_rng(0)
    bad = 0
    for _ in range(draws):
        y = rng.normal(size=(int(rng.integers(1, 64)), 2, env.n)) * rng.choice([1e-3, 1.0, 1e3])
        product = np.zeros_like(y)
        np.multiply(y[..., :-1], head, out=product[..., 1:])
        product[..., :-1] += y[..., 1:] * tail
        bad += not np.array_equal(torch.from_numpy(y).matmul(coupling).numpy(), product)
    return bad


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-envs", type=int, nargs="+", default=[8, 32])
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--draws", type=int, default=2000, help="random states for the coupling-product check")
    parser.add_argument("--no-physics", action="store_true", help="a stub for the physics (the host's part alone)")
    parser.add_argument("--out", default=None, help="also write the JSON here")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)  # as the CLI and env_speed.py run the env: a second torch thread costs ~2 ms a window
    result = {"ms_per_step": {str(n): breakdown(n, args.steps, not args.no_physics) for n in args.num_envs},
              "steps": args.steps, "physics": "stub" if args.no_physics else "mujoco",
              "coupling_product_bit_mismatches": coupling_mismatches(args.draws), "draws": args.draws,
              "machine": fingerprint(), "command": " ".join(["python", *sys.argv])}
    print(json.dumps(result))
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
