"""Does the shared reward pay for R2's reaction to contact? Each fictitious-play pair with a head-link reflex
added to its learned R2, in the paper's direction and against it, on the same seeded tasks.

    python experiments/r2_sign.py run_dir=results/paper_noreflex out=results/probes/r2_sign tests=100 seed=8400 env.num_threads=2 controller.r2_reflex_gain=null

The issue's "R2 reacts to contact" is the head link's split u2(f1 < 0) - u2(f1 > 0) >= 0.1; the learned R2s
split by less. Here every run under ``run_dir`` (a seed) meets ``tests`` tasks with its learned pair and with
the pair whose R2 adds ``gain x (-tanh f1)`` to its head-link action (``ReflexR2`` over the learned R2; gain
> 0 is the paper's Fig. 11 direction, < 0 the opposite). Records are pooled over runs, as evaluate.py pools
Table I. Each reflex is paired against the learned pair and against the reflex of the opposite sign, on
success, velocity and the shared reward per second of task (what both players' training maximises), and the
split each one makes is measured on the same rollouts. If the reward paid for a larger split of one sign,
the paired differences would show it; if it does not, R2's training has nothing that selects the split.
Run it on probe seeds, not the evaluation seed.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from tensordict.nn import TensorDictSequential

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from snakerl.cli import entry, output_dir, scenario_envs, write_report  # noqa: E402
from snakerl.config import ConfigError  # noqa: E402
from snakerl.evaluation.metrics import (REWARD_RATE, paired_difference, pool_tests, r2_response,  # noqa: E402
                                        summarise)
from snakerl.evaluation.runner import controller_policy, run_dirs, run_tests  # noqa: E402
from snakerl.policies.r2 import ReflexR2  # noqa: E402

CONTROLLER = "obstacle_aware_ppoc_cpg"
GAINS = (0.5, 1.5)  # |gain| on a2: tanh(f1) ~ +-0.5 on a firm contact, so u2 moves by about +-0.06 and +-0.18
KEYS = ("success_rate", "avg_linear_velocity", REWARD_RATE)
VARIANTS = ("learned",) + tuple(f"{side}_{g}" for g in GAINS for side in ("paper", "opposite"))


def variant_policy(name: str, learned: TensorDictSequential) -> TensorDictSequential:
    """``learned`` itself, or with ``ReflexR2`` over its R2: ``paper_g`` adds +g x (-tanh f1), ``opposite_g`` -g."""
    if name == "learned":
        return learned
    side, gain = name.split("_")
    c1, r2, mixer = learned.module
    return TensorDictSequential(c1, ReflexR2("contact", float(gain) * (1 if side == "paper" else -1), 1, base=r2),
                                mixer)


def split(records: list[dict]) -> dict:
    """The head-link split of the triggered steps of ``records`` (None where a side saw no contact)."""
    samples = [r["r2"] for r in records if r["r2"] is not None]
    u2 = r2_response(np.concatenate(samples) if samples else np.zeros((0, 3)))["head_u2"]
    value = u2["f1_neg"] - u2["f1_pos"] if None not in (u2["f1_neg"], u2["f1_pos"]) else None
    return {"f1_neg": u2["f1_neg"], "f1_pos": u2["f1_pos"], "split": value}


@entry
def main(cfg, raw):
    run_dir = Path(cfg.run_dir or "")
    runs = [r for r in run_dirs(run_dir) if (r / "fictitious_play" / "r2.pt").exists()]
    if not runs:
        raise ConfigError(f"run_dir={cfg.run_dir!r} is invalid: allowed a run or sweep with a trained R2")
    if not cfg.out:
        raise ConfigError("out=None is invalid: allowed a directory for the sign table")
    out = output_dir("out", cfg.out)
    env_cfg = scenario_envs()["test"]
    tests = cfg.tests or cfg.budget.eval_tests
    records: dict[str, list[dict]] = {v: [] for v in VARIANTS}
    for run in runs:
        learned = controller_policy(CONTROLLER, cfg, env_cfg, run)
        for name in VARIANTS:
            records[name].append(run_tests(env_cfg, variant_policy(name, learned), tests, cfg.budget.eval_max_steps,
                                           cfg.seed))
            print(run.name, name, float(records[name][-1]["success"].mean()), flush=True)
    pooled = {name: pool_tests(recs) for name, recs in records.items()}

    def paired(a: str, b: str) -> dict:
        d = paired_difference(pooled[a], pooled[b], seed=cfg.seed, keys=KEYS)
        return {k: {"mean": d[k], "ci95": d["ci95"][k]} for k in KEYS}

    rows = {}
    for name in VARIANTS:
        row = summarise(pooled[name], seed=cfg.seed)
        rows[name] = {k: row[k] for k in KEYS} | {
            "split": split(records[name]),
            "split_by_run": {run.name: split([r])["split"] for run, r in zip(runs, records[name])},
            "minus_learned": paired(name, "learned")}
    against = {f"paper_minus_opposite_{g}": paired(f"paper_{g}", f"opposite_{g}") for g in GAINS}
    result = {"run_dir": str(run_dir), "runs": [r.name for r in runs], "tests_per_run": tests, "seed": cfg.seed,
              "rows": rows, "paper_minus_opposite": against}
    lines = [f"The learned R2 plus a head-link reflex gain x (-tanh f1) (gain > 0: the paper's direction), "
             f"{len(runs)} run(s) of {run_dir} x {tests} test tasks, seed {cfg.seed}, pooled "
             "(experiments/r2_sign.py)", "",
             "| R2 | head u2 split (per run) | success | minus learned | velocity minus learned (m/s) | "
             "reward/s | minus learned |", "|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        d = r["minus_learned"]
        per_run = " / ".join(_num(v) for v in r["split_by_run"].values())
        lines.append(f"| {name} | {_num(r['split']['split'])} ({per_run}) | {r['success_rate']:.3f} | "
                     f"{_ci(d['success_rate'])} | {_ci(d['avg_linear_velocity'])} | {r[REWARD_RATE]:.3f} | "
                     f"{_ci(d[REWARD_RATE])} |")
    lines += ["", "| paired | success | velocity (m/s) | reward/s |", "|---|---|---|---|"]
    for label, d in against.items():
        lines.append(f"| {label} | " + " | ".join(_ci(d[k]) for k in KEYS) + " |")
    write_report(out, "r2_sign", result, lines)


def _num(value) -> str:
    return "-" if value is None else f"{value:+.3f}"


def _ci(d: dict) -> str:
    return f"{d['mean']:+.3f} [{d['ci95'][0]:+.3f}, {d['ci95'][1]:+.3f}]"


if __name__ == "__main__":
    main()
