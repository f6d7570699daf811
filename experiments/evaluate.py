"""Evaluate the trained controllers of a run (or of every run in a sweep): Table I.

    python experiments/evaluate.py run_dir=results/paper tests=100 seed=0 out=results/paper
    python experiments/evaluate.py run_dir=results/pretrain env=free env.goal.level=2   # another scenario

The test scenario is used unless ``env=`` is given; the figures are drawn for the test scenario only. Without
``out`` everything goes to ``run_dir``; with ``out`` everything (metrics.json, table.md and the figures, named
with the scenario they show) goes to ``out`` and nothing under ``run_dir`` changes. ``out`` and every network
file are checked before the first test runs.
"""

from __future__ import annotations

from pathlib import Path


from snakerl.cli import entry, env_chosen, output_dir, scenario_envs
from snakerl.config import ConfigError
from snakerl.evaluation.plots import make_figures, snapshot_dirs
from snakerl.evaluation.runner import case_env, cases, controller_policy, evaluate_run, run_dirs


def check_networks(cfg, env_cfg, run_dir: Path) -> None:
    """Load every network file the evaluation and the figures will use (a second or two), so that a broken,
    refused or misfitting file stops the script before any test runs."""
    for run in run_dirs(run_dir):
        for name, case in cases(cfg).items():
            if case.trained(run):
                controller_policy(name, cfg, case_env(name, env_cfg), run)
        for snapshot in snapshot_dirs(run) if env_cfg.scenario == "test" else []:
            controller_policy("obstacle_aware_ppoc_cpg", cfg, env_cfg, run, stage_dir=snapshot)


@entry
def main(cfg, raw):
    if not cfg.run_dir or not Path(cfg.run_dir).is_dir():
        raise ConfigError(f"run_dir={cfg.run_dir!r} is invalid: allowed an existing run or sweep directory")
    out = output_dir("out", cfg.out) if cfg.out else None
    if out is not None and out.resolve() == Path(cfg.run_dir).resolve():
        out = None  # out=run_dir: the run's own figures, under their own names
    env_cfg = cfg.env if env_chosen() else scenario_envs(cfg)["test"]
    check_networks(cfg, env_cfg, Path(cfg.run_dir))
    metrics = evaluate_run(cfg, env_cfg, Path(cfg.run_dir))
    if env_cfg.scenario == "test":
        make_figures(Path(cfg.run_dir), cfg, env_cfg, out, metrics["r2_response_by_run"])


if __name__ == "__main__":
    main()
