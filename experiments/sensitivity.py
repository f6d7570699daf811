"""How much the results depend on the world's contact and actuator values: the same trained controllers on the
same seeded test tasks under each setting of ``SETTINGS``.

    python experiments/sensitivity.py run_dir=results/paper/seed0 out=results/sensitivity tests=100 seed=0

Each setting is a list of ``env.*`` overrides applied on top of the test scenario and the command line's own
``env.*`` overrides; its evaluation goes to ``<out>/<setting>/`` (metrics.json, table.md) and
``<out>/table.md`` folds them: one row per setting and Table I controller.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path


from hydra import compose
from hydra.core.hydra_config import HydraConfig

from snakerl.cli import entry, run_and_out
from snakerl.training.checkpoint import write_text_atomic
from snakerl.config import to_object
from snakerl.evaluation.metrics import COLUMNS, METRICS
from snakerl.evaluation.runner import PAPER_ROWS, evaluate_run

SETTINGS = {  # name -> env overrides; "chosen" is the world configs/env/base.yaml describes, mu_1.0_everywhere the
    # contacts as they were before friction was chosen (MuJoCo's default everywhere)
    "chosen": [],
    "mu_1.0_everywhere": ["env.robot.shell_friction=1.0", "env.robot.skin_friction=1.0"],
    "mu_0.6_everywhere": ["env.robot.shell_friction=0.6", "env.robot.skin_friction=0.6"],
    "mu_0.3_everywhere": ["env.robot.shell_friction=0.3", "env.robot.skin_friction=0.3"],
    "wheels_touch_posts": ["env.robot.wheels_touch_obstacles=true"],
    "lag_0.2s": ["env.robot.pneumatics.lag=0.2"],
}


def setting_env(overrides: list[str]):
    """The test scenario with the command line's env.* overrides, then the setting's."""
    cli = [o for o in HydraConfig.get().overrides.task if o.lstrip("+~").startswith("env.")]
    return to_object(compose("config", overrides=["env=test", *cli, *overrides])).env


def fold(results: dict[str, dict], tests: int, seed: int) -> str:
    lines = [f"Sensitivity of the Table I controllers to the world: {tests} test tasks, seed {seed}, "
             "each setting's overrides on top of configs/env (experiments/sensitivity.py)", "",
             "| Setting | Overrides | Method | " + " | ".join(COLUMNS[k] for k in METRICS)
             + " | Failures s / m / t |", "|---" * (len(METRICS) + 4) + "|"]
    for name, metrics in results.items():
        for method, m in metrics["controllers"].items():
            f = m["failures"]
            cells = [f"{m[k]:.3f}" for k in METRICS] + [f"{f['starvation']} / {f['missed']} / {f['timeout']}"]
            lines.append(f"| {name} | {' '.join(SETTINGS[name]) or '(none)'} | {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


@entry
def main(cfg, raw):
    _, out = run_and_out(cfg, "settings' results")
    results = {}
    for name, overrides in SETTINGS.items():
        results[name] = evaluate_run(replace(cfg, out=str(out / name)), setting_env(overrides), Path(cfg.run_dir),
                                     PAPER_ROWS)
    text = fold(results, cfg.tests or cfg.budget.eval_tests, cfg.seed)
    write_text_atomic(text, out / "table.md")
    print(text, end="")


if __name__ == "__main__":
    main()
