"""How closely the mujoco_warp backend follows MuJoCo's C engine (docs/physics_backends.md; tests/test_warp.py).

    PYTHONPATH=. python experiments/bench/warp_parity.py [--steps 100] [--snakes 4] [--no-multiccd] [--out FILE]

Both engines get the same travelling-wave torques, control window after control window. The first half of the
snakes run free on the ground (no post nearby): their qpos are compared after every window, the engines each
stepping on from their own state. The second half crawl along a corridor of posts; since the engines' box-cylinder
contacts differ (see the docs), each of their windows starts both engines from the C engine's state, so that the
touch sensors are compared from the same states: their contact vectors f (Eq. 1) must agree in sign wherever
either engine reports a clear contact, |f| > ``CLEAR`` N. ``--no-multiccd`` turns MuJoCo's multi-contact
convex collisions off in both engines (a diagnostic: the project's model keeps them; a second set of kernels).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

CLEAR = 0.1  # N: a contact vector entry this large is a contact, not the onset or release of one


def corridor(i: int, n_obstacles: int) -> np.ndarray:
    """Posts alternating left and right of snake ``i``'s body, a little closer for each ``i`` [n_obstacles, 3]."""
    j = np.arange(n_obstacles)
    x = 0.02 - 0.075 * j - 0.01 * i
    y = np.where(j % 2 == 0, 1.0, -1.0) * (0.045 + 0.005 * i)
    return np.stack([x, y, np.zeros(n_obstacles)], axis=1)


def wave(step: int, num_envs: int, k: int, n: int, dt: float, max_torque: float) -> np.ndarray:
    """Window ``step``'s torques [N, K, n]: a head-to-tail wave of period 1.2 s, each snake at its own phase."""
    t = (step * k + np.arange(k)) * dt
    phase = (2 * np.pi * t[None, :, None] / 1.2 - np.arange(n)[None, None, :] * np.pi / 3
             + np.arange(num_envs)[:, None, None] * 0.7)
    return max_torque * np.sin(phase)


def run_parity(cfg, num_envs: int = 4, steps: int = 100, device: str = "cpu", multiccd: bool = True) -> dict:
    """Step both engines through ``steps`` windows; returns the free snakes' qpos differences [steps], the
    post snakes' one-window qpos differences [steps] and their contact vectors ``f_c``, ``f_w`` [steps, m, 2(n+1)],
    the seconds each engine took, and the warp physics itself (for further checks)."""
    from snakerl.robot.batch import BatchPhysics
    from snakerl.robot.builder import build_snake, contact_vector
    from snakerl.robot.warp_batch import WarpBatchPhysics

    snake = build_snake(cfg)
    if not multiccd:
        import mujoco

        snake.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_MULTICCD
    c, w = BatchPhysics(snake, num_envs, 1), WarpBatchPhysics(snake, num_envs, device)
    free, posts = np.arange(num_envs) < num_envs // 2, np.arange(num_envs) >= num_envs // 2
    for i in np.flatnonzero(posts):
        c.obstacles[i] = w.obstacles[i] = corridor(i, snake.n_obstacles)
    out = {"free_qpos_diff": [], "forced_qpos_diff": [], "f_c": [], "f_w": [], "seconds_c": 0.0, "seconds_w": 0.0}
    for step in range(steps):
        torque = wave(step, num_envs, cfg.substeps, snake.n_links, cfg.physics_dt, cfg.robot.pneumatics.max_torque)
        state = w.state
        state[posts] = c.state[posts]
        w.state = state
        start = time.perf_counter()
        touch_c = c.step(torque)[0]
        out["seconds_c"] += time.perf_counter() - start
        start = time.perf_counter()
        touch_w = w.step(torque)[0]
        out["seconds_w"] += time.perf_counter() - start
        if c.diverged.any() or w.diverged.any():
            raise RuntimeError(f"a snake diverged at window {step}: C {c.diverged}, warp {w.diverged}")
        diff = np.abs(c.qpos - w.qpos).max(axis=1)
        out["free_qpos_diff"].append(diff[free].max())
        out["forced_qpos_diff"].append(diff[posts].max())
        out["f_c"].append(contact_vector(touch_c[posts]))
        out["f_w"].append(contact_vector(touch_w[posts]))
    out = {k: np.asarray(v) for k, v in out.items()}
    out["physics"] = w
    return out


def sign_agreement(f_c: np.ndarray, f_w: np.ndarray, clear: float = CLEAR) -> dict:
    """Among the entries where either engine reports a clear contact: how many, the share with the same sign
    in both, and how many have opposite signs (the rest: one engine reports none, at an onset or release)."""
    either = (np.abs(f_c) > clear) | (np.abs(f_w) > clear)
    product = np.sign(f_c[either]) * np.sign(f_w[either])
    return {"clear": int(either.sum()), "same_sign": float((product > 0).mean()) if either.any() else float("nan"),
            "opposite": int((product < 0).sum())}


def main() -> None:
    from snakerl import compose

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--snakes", type=int, default=4)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--no-multiccd", action="store_true")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    run = run_parity(compose(["env=train"]).env, args.snakes, args.steps, args.device, not args.no_multiccd)
    forced = run["forced_qpos_diff"]
    report = {"steps": args.steps, "snakes": args.snakes, "device": args.device, "multiccd": not args.no_multiccd,
              "free_qpos_max_abs_diff_end": float(run["free_qpos_diff"][-1]),
              "free_qpos_max_abs_diff_any": float(run["free_qpos_diff"].max()),
              "posts_one_window_qpos_diff_median": float(np.median(forced)),
              "posts_one_window_qpos_diff_max": float(forced.max()),
              "contact_signs": sign_agreement(run["f_c"], run["f_w"]),
              "seconds_c": round(float(run["seconds_c"]), 2), "seconds_w": round(float(run["seconds_w"]), 2)}
    text = json.dumps(report, indent=1)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
