"""Algorithm 1's V^i measured on fixed seeded tasks instead of the training batches' rewards.

    python experiments/diagnostics/phase_values.py run_dir=results/paper tests=32 seed=8300 env.num_threads=1

During fictitious play V^i is the mean reward of a phase's last 3 training batches: a still-learning stochastic
pair, collectors restarted at different points of the episode cycle, a standard error about the size of
epsilon. Here every fictitious-play snapshot's frozen pair (``fictitious_play/snapshots/<phase>``: V^0's
``evaluation``, then R1, C2, ...) and the final single players replay the same ``tests`` seeded episodes of the
training field, each acting on its mean (``deterministic``) and sampling as in training (``sampling``, the
same torch seed for every controller). Two values per episode:

- ``v_s0``: the discounted return from the reset, sum gamma^t r_t, the V^i(s0) of Algorithm 1 (with gamma =
  0.99 its weight halves every ~7 s, so it is mostly the reset's goal and field, which every controller meets
  alike);
- ``episode_reward``: the undiscounted reward of the whole episode, Fig. 8's y axis (later goals are drawn from
  the same seeded stream, in the order the snakes reach them).

``phase_values.json`` and ``phase_values.md`` (in ``run_dir``, or ``out``) give each mean with a 95%
bootstrap interval and the paired differences V^i - V^{i-1} and fictitious play minus the single players.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type


from snakerl import make_env
from snakerl.cli import entry, output_dir, scenario_envs, write_report
from snakerl.evaluation.metrics import BOOTSTRAP
from snakerl.evaluation.plots import snapshot_dirs
from snakerl.evaluation.runner import controller_policy, run_dirs

MODES = {"deterministic": ExplorationType.DETERMINISTIC, "sampling": ExplorationType.RANDOM}
SINGLE_PLAYERS = {"single_player": "single_player_ppoc_cpg", "single_player_damped": "single_player_damped"}


def returns(env_cfg, policy, tests: int, seed: int, mode: str, gamma: float) -> dict[str, np.ndarray]:
    env = make_env(env_cfg, num_envs=tests, seed=seed, policy=policy)
    torch.manual_seed(seed)
    discount, v_s0, total = 1.0, np.zeros(tests), np.zeros(tests)
    td = env.reset()
    with torch.no_grad(), set_exploration_type(MODES[mode]):
        for _ in range(env_cfg.episode_steps):
            td = env.step(policy(td))
            reward = td.get(("next", "reward")).squeeze(-1).double().numpy()
            v_s0 += discount * reward
            total += reward
            discount *= gamma
            td = env.step_mdp(td)
    env.close()
    return {"v_s0": v_s0, "episode_reward": total}


def mean_ci(x: np.ndarray, seed: int) -> dict:
    """Mean of per-episode values (or paired differences) with a 95% bootstrap interval."""
    rng = np.random.default_rng(seed)
    means = [x[rng.integers(0, len(x), len(x))].mean() for _ in range(BOOTSTRAP)]
    return {"mean": float(x.mean()), "ci95": [float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))]}


def measure_run(cfg, env_cfg, run: Path, tests: int) -> dict:
    """Every controller's per-episode values, and the paired differences that Algorithm 1 and Fig. 8 read."""
    controllers = {p.name: controller_policy("obstacle_aware_ppoc_cpg", cfg, env_cfg, run, p)
                   for p in snapshot_dirs(run)}
    phases = list(controllers)
    for stage, name in SINGLE_PLAYERS.items():
        if (run / stage / "c1.pt").exists():
            controllers[stage] = controller_policy(name, cfg, env_cfg, run)
    out = {}
    for mode in MODES:
        values = {name: returns(env_cfg, policy, tests, cfg.seed, mode, cfg.algo.ppo.gamma)
                  for name, policy in controllers.items()}
        pairs = [(b, a) for a, b in zip(phases, phases[1:])]
        pairs += [(phases[-1], sp) for sp in SINGLE_PLAYERS if sp in values and phases]
        out[mode] = {
            "values": {name: {k: mean_ci(v, cfg.seed) for k, v in vals.items()} for name, vals in values.items()},
            "differences": {f"{a} - {b}": {k: mean_ci(values[a][k] - values[b][k], cfg.seed) for k in values[a]}
                            for a, b in pairs},
        }
        print(run, mode, {n: round(v["v_s0"]["mean"], 2) for n, v in out[mode]["values"].items()}, flush=True)
    return out


def _cell(d: dict) -> str:
    return f"{d['mean']:+.1f} [{d['ci95'][0]:+.1f}, {d['ci95'][1]:+.1f}]"


@entry
def main(cfg, raw):
    run_dir = Path(cfg.run_dir or "")
    runs = [r for r in run_dirs(run_dir) if snapshot_dirs(r)]
    env_cfg = scenario_envs(cfg)["train"]
    tests = cfg.tests or 32
    result = {"tests": tests, "seed": cfg.seed, "gamma": cfg.algo.ppo.gamma,
              "runs": {str(r.relative_to(run_dir)) if r != run_dir else ".": measure_run(cfg, env_cfg, r, tests)
                       for r in runs}}
    out = output_dir("out", cfg.out) if cfg.out else run_dir
    lines = [f"V on {tests} fixed seeded training-field episodes, seed {cfg.seed} (experiments/phase_values.py): "
             "mean [95% bootstrap interval]", "",
             "| run | acting | compared | V(s0) difference | episode reward difference |", "|---|---|---|---|---|"]
    for run, modes in result["runs"].items():
        for mode, block in modes.items():
            for label, d in block["differences"].items():
                lines.append(f"| {run} | {mode} | {label} | {_cell(d['v_s0'])} | {_cell(d['episode_reward'])} |")
    write_report(out, "phase_values", result, lines)


if __name__ == "__main__":
    main()
