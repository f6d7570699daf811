"""How much could any R2 add in this world? The fictitious-play pair with its R2 replaced by a fixed reflex.

    python experiments/r2_headroom.py run_dir=results/probes/r2_wide_long out=results/probes/r2_headroom tests=50 seed=8200

A diagnostic, not a controller: it bounds what R2 learning can buy. Each reflex of ``REFLEXES`` replaces R2's
output by a fixed rule of the observation (the same C1 and mixer, so triggered steps are damped as with R2);
"neutral" holds u2 = 0.5 (``NeutralR2``). Every reflex meets the same seeded tasks; ``<out>/table.md`` gives
success and velocity, each paired against "neutral" with a 95% bootstrap interval. Run it on probe seeds, not
the evaluation seed: the reflex grid is a search.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from tensordict.nn import TensorDictSequential

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from snakerl.cli import entry, pair_run_and_out, scenario_envs  # noqa: E402
from snakerl.evaluation.metrics import paired_difference, summarise  # noqa: E402
from snakerl.evaluation.runner import controller_policy, run_tests  # noqa: E402
from snakerl.policies.r2 import ReflexR2  # noqa: E402
from snakerl.training.checkpoint import write_text_atomic  # noqa: E402

REFLEXES = {"neutral": None, "learned": None}
for _source in ("contact", "bearing"):
    for _gain in (-1.5, 1.5):
        for _links in (1, 4):
            REFLEXES[f"{_source}_gain{_gain:+.1f}_links{_links}"] = (_source, _gain, _links)


@entry
def main(cfg, raw):
    run, out = pair_run_and_out(cfg, "headroom table")
    env_cfg = scenario_envs()["test"]
    learned = controller_policy("obstacle_aware_ppoc_cpg", cfg, env_cfg, run)
    neutral = controller_policy("obstacle_aware_r2_neutral", cfg, env_cfg, run)
    c1, _, mixer = learned.module
    tests = cfg.tests or cfg.budget.eval_tests
    records = {}
    for name, spec in REFLEXES.items():
        policy = {"neutral": neutral, "learned": learned}.get(name) or TensorDictSequential(c1, ReflexR2(*spec), mixer)
        records[name] = run_tests(env_cfg, policy, tests, cfg.budget.eval_max_steps, cfg.seed)
        print(name, float(records[name]["success"].mean()), flush=True)
    rows = {}
    for name, rec in records.items():
        row = summarise(rec, seed=cfg.seed)
        diff = paired_difference(rec, records["neutral"], seed=cfg.seed)
        rows[name] = {"success_rate": row["success_rate"], "avg_linear_velocity": row["avg_linear_velocity"],
                      "minus_neutral": {k: {"mean": diff[k], "ci95": diff["ci95"][k]}
                                        for k in ("success_rate", "avg_linear_velocity")}}
    write_text_atomic(json.dumps({"run_dir": str(run), "tests": tests, "seed": cfg.seed, "rows": rows}, indent=2),
                      out / "headroom.json")
    lines = [f"R2 headroom: {run}'s C1 and mixer, R2 replaced by a fixed rule; {tests} test tasks, seed {cfg.seed} "
             "(experiments/r2_headroom.py)", "", "| R2 | success | velocity (m/s) | success minus neutral | "
             "velocity minus neutral |", "|---|---|---|---|---|"]
    for name, r in rows.items():
        d = r["minus_neutral"]
        lines.append(f"| {name} | {r['success_rate']:.3f} | {r['avg_linear_velocity']:.3f} | "
                     f"{_ci(d['success_rate'])} | {_ci(d['avg_linear_velocity'])} |")
    write_text_atomic("\n".join(lines) + "\n", out / "table.md")
    print((out / "table.md").read_text())


def _ci(d) -> str:
    return f"{d['mean']:+.3f} [{d['ci95'][0]:+.3f}, {d['ci95'][1]:+.3f}]"


if __name__ == "__main__":
    main()
