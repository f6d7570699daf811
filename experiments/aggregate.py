"""Fold a sweep's per-job evaluation results into one Table I with mean and spread across seeds.

    python experiments/train.py -m seed=0,1,2              # a sweep: multirun/DATE/TIME/{0,1,2}/
    python experiments/aggregate.py sweep_dir=multirun/DATE/TIME

Every sub-directory of the sweep directory holding a ``metrics.json`` (what ``experiments/evaluate.py`` and
the pipeline's evaluate stage write) is one job; a ``metrics.json`` in the sweep directory itself (evaluate
run over the whole sweep) is not a job and is ignored. The job's seed is read from its ``.hydra/config.yaml``
when Hydra wrote one. Writes ``<sweep_dir>/aggregate.md`` (the table: mean +- std across jobs per metric,
the paper's numbers beside) and ``<sweep_dir>/aggregate.json`` (mean, std, 95% intervals averaged over jobs,
and every job's numbers), and prints the table. The std is the population std over jobs (ddof = 0), the
same spread ``evaluate.py`` reports for a sweep directory.

``sweep_dir=DIR`` is an alias of ``run_dir=DIR``: the root config has no ``sweep_dir`` key, so the command
line is rewritten before Hydra parses it (``sweep_dir=``, ``+sweep_dir=`` and ``++sweep_dir=`` all become
``run_dir=``); ``run_dir=DIR`` works as well. Unless ``hydra.run.dir`` is given, Hydra's own output (its
log and ``.hydra/``) goes to ``<sweep_dir>/.aggregate`` rather than to a new ``outputs/DATE/TIME``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


from omegaconf import OmegaConf

from snakerl.cli import entry, fail
from snakerl.config import ConfigError
from snakerl.evaluation.metrics import COLUMNS, METRICS, PAPER_TABLE_I
from snakerl.evaluation.runner import mean_over_runs
from snakerl.training.checkpoint import write_text_atomic

ALIAS = "sweep_dir"
HYDRA_SUBDIR = ".aggregate"


def rewrite_argv(argv: list[str]) -> list[str]:
    """``sweep_dir=DIR`` -> ``run_dir=DIR`` (and Hydra's output under DIR/.aggregate unless hydra.run.dir is set)."""
    out, sweep = [], None
    for arg in argv:
        key, sep, value = arg.partition("=")
        if sep and key.lstrip("+") == ALIAS:
            if sweep is not None:
                fail(ConfigError(f"{ALIAS}={value!r} is invalid: allowed one {ALIAS} or run_dir, not both"))
            sweep = value
            arg = f"run_dir={value}"
        elif sep and key.lstrip("+") == "run_dir":
            if sweep is not None:
                fail(ConfigError(f"run_dir={value!r} is invalid: allowed one {ALIAS} or run_dir, not both"))
            sweep = value
        out.append(arg)
    if sweep and not Path(sweep).is_dir():  # checked before Hydra creates <sweep_dir>/.aggregate
        fail(ConfigError(f"{ALIAS}={sweep!r} is invalid: allowed an existing sweep directory"))
    if sweep and not any(a.partition("=")[0].lstrip("+") == "hydra.run.dir" for a in out):
        out.append(f"hydra.run.dir={Path(sweep) / HYDRA_SUBDIR}")
    return out


def job_metrics(sweep: Path) -> dict[str, dict]:
    """job name (sub-directory, relative to ``sweep``) -> its metrics.json, in name order."""
    paths = sorted(p for p in sweep.glob("*/metrics.json") if p.parent.name != HYDRA_SUBDIR)
    return {str(p.parent.relative_to(sweep)): json.loads(p.read_text()) for p in paths}


def job_seed(job_dir: Path) -> int | None:
    config = job_dir / ".hydra" / "config.yaml"
    if not config.exists():
        return None
    seed = OmegaConf.load(config).get("seed")
    return int(seed) if seed is not None else None


def aggregate(sweep: Path) -> dict:
    """The summary ``aggregate.json`` holds: {"jobs": {job: {"seed"}}, "controllers": {name: {...}}}."""
    per_job = job_metrics(sweep)
    if not per_job:
        raise ConfigError(f"{ALIAS}={str(sweep)!r} is invalid: allowed a sweep directory whose job sub-directories "
                          "hold metrics.json (run experiments/evaluate.py or the pipeline first)")
    folded = mean_over_runs({job: m["controllers"] for job, m in per_job.items()})
    controllers = {}
    for name, m in folded.items():
        controllers[name] = {
            "jobs": len(m["seeds"]),
            "tests": m["tests"],
            "mean": {k: m[k] for k in METRICS},
            "std": m["std_across_seeds"],
            "ci95_mean_over_jobs": m["ci95"],
            "per_job": {job: {k: r[k] for k in METRICS} for job, r in m["seeds"].items()},
        }
    jobs = {job: {"seed": job_seed(sweep / job)} for job in per_job}
    return {"sweep_dir": str(sweep), "jobs": jobs, "controllers": controllers}


def table(summary: dict) -> str:
    jobs = summary["jobs"]
    seeds = [j["seed"] for j in jobs.values()]
    seed_text = ", ".join(str(s) for s in seeds) if all(s is not None for s in seeds) else "unknown"
    lines = [f"Performance comparison over {len(jobs)} sweep job(s) (seeds: {seed_text}): mean +- std across jobs",
             "", "| Method | jobs | " + " | ".join(COLUMNS[k] for k in METRICS) + " |",
             "|---|---|" + "---|" * len(METRICS)]
    for name, c in summary["controllers"].items():
        cells = [f"{c['mean'][k]:.3f} +- {c['std'][k]:.3f}" for k in METRICS]
        lines.append(f"| {name} (ours) | {c['jobs']} | " + " | ".join(cells) + " |")
        if name in PAPER_TABLE_I:
            lines.append(f"| {name} (paper) | | " + " | ".join(f"{PAPER_TABLE_I[name][k]}" for k in METRICS) + " |")
    return "\n".join(lines) + "\n"


@entry
def main(cfg, raw) -> dict:
    if not cfg.run_dir or not Path(cfg.run_dir).is_dir():
        raise ConfigError(f"{ALIAS}={cfg.run_dir!r} is invalid: allowed an existing sweep directory")
    sweep = Path(cfg.run_dir)
    summary = aggregate(sweep)
    text = table(summary)
    write_text_atomic(json.dumps(summary, indent=2), sweep / "aggregate.json")
    write_text_atomic(text, sweep / "aggregate.md")
    print(text, end="")
    return summary


if __name__ == "__main__":
    sys.argv[1:] = rewrite_argv(sys.argv[1:])
    main()
