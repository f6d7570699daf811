"""Export a trained controller as one self-contained file, or check exported files in closed loop.

    python experiments/export.py run_dir=results/paper/seed0 format=onnx out=aware.onnx        # C1 + R2 + mixer
    python experiments/export.py run_dir=results/paper/seed0 stage=vanilla format=pt2 out=vanilla.pt2
    python experiments/export.py run_dir=results/paper check=true tests=100 seed=0 out=results/export

``stage`` names the trained stage directory (default ``fictitious_play``: Table I's obstacle-aware row; also
``pretrain``, ``single_player``, ``single_player_damped``, ``vanilla``, ``train_<controller>``); the policy is
the one :func:`snakerl.load_controller` returns, deterministic, with the settings the run recorded. ``out``
defaults to ``<run_dir>/<stage>.<format>``. The file's inputs, outputs and metadata: docs/export.md.

``check=true`` exports the stage of every run under ``run_dir`` (a run or a sweep) in ``format`` (default: both)
into a temporary directory, drives the test tasks with each file while the eager policy acts on the same
observations, and writes ``closed_loop_<stage>.json`` and ``.md`` into ``out`` (default ``run_dir``); it exits 1
when a file's actions differ by more than 1e-5 or its success rate differs from the eager run's.
"""

from __future__ import annotations

import logging
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

from snakerl.cli import entry, output_dir, output_file, write_report
from snakerl.config import EXPORT_FORMATS, ConfigError
from snakerl.controllers import spec_of
from snakerl.evaluation.runner import run_dirs, stage_setup
from snakerl.export import TOLERANCE, closed_loop, export_policy, export_stage, passed, stage_source
from snakerl.machine import fingerprint
from snakerl.training.loop import RunStopped

DEFAULT_STAGE = "fictitious_play"
log = logging.getLogger(__name__)


def export_one(cfg, run: Path, stage: str) -> Path:
    if run_dirs(run) != [run]:
        raise ConfigError(f"run_dir={cfg.run_dir!r} is invalid: allowed one run, not a sweep (e.g. "
                          f"{run_dirs(run)[0]})")
    if cfg.format is None:
        raise ConfigError(f"format=None is invalid: allowed {'|'.join(EXPORT_FORMATS)}")
    out = output_file("out", cfg.out) if cfg.out else run / f"{stage}.{cfg.format}"
    if out.suffix != f".{cfg.format}":
        raise ConfigError(f"out={str(out)!r} is invalid: allowed a path ending in .{cfg.format} (format={cfg.format})")
    row = export_stage(run / stage, {cfg.format: out})["source"]["row"]
    log.info("exported %s of %s (%s) to %s", stage, run, row, out)
    return out


def check_runs(cfg, run: Path, stage: str) -> dict:
    out = output_dir("out", cfg.out) if cfg.out else run
    runs = run_dirs(run)
    setups = {r: stage_setup(r / stage) for r in runs}  # every network file loads before any test runs
    tests, steps = cfg.tests or cfg.budget.eval_tests, cfg.steps or cfg.budget.eval_max_steps
    formats = [cfg.format] if cfg.format else list(EXPORT_FORMATS)
    result = {"command": " ".join(["python", *sys.argv]), "stage": stage, "tests": tests, "max_steps": steps,
              "seed": cfg.seed, "tolerance": TOLERANCE, "machine": fingerprint(), "runs": {}}
    for r, (policy, env_cfg, row) in setups.items():
        label = str(r.relative_to(run)) if r != run else r.name
        log.info("closed-loop check of %s (%s): %d tests of up to %d steps, %s", r / stage, row, tests, steps,
                 "|".join(formats))
        with tempfile.TemporaryDirectory() as tmp:
            paths = {fmt: Path(tmp) / f"{stage}.{fmt}" for fmt in formats}
            metadata = export_policy(policy, env_cfg, paths, stage_source(r / stage, row))
            env = replace(env_cfg, num_threads=cfg.env.num_threads)
            result["runs"][label] = {"row": row, "source": metadata["source"]} | closed_loop(
                paths, policy, env, tests, steps, cfg.seed)
    result["passed"] = all(passed(res) for res in result["runs"].values())
    write_report(out, f"closed_loop_{stage}", result, table(result, formats))
    return result


def table(result: dict, formats: list[str]) -> list[str]:
    lines = [f"Closed-loop check of `{result['stage']}`: {result['tests']} seeded test tasks (seed {result['seed']}), "
             f"up to {result['max_steps']} steps, on {result['machine']['cpu']}.", "",
             f"    {result['command']}", "",
             "| run | file | max abs action diff | max abs state diff | success (eager) | success (file) | "
             "file minus eager [95% paired CI] | same outcome | same path |", "|---|---|---|---|---|---|---|---|---|"]
    for label, res in result["runs"].items():
        for fmt in formats:
            r = res[fmt]
            state = max((v for k, v in r["max_abs_diff"].items() if k != "action"), default=0.0)
            lo, hi = r["minus_eager"]["ci95"]["success_rate"]
            lines.append(f"| {label} | {fmt} | {r['max_abs_diff']['action']:.2g} | {state:.2g} | "
                         f"{res['eager']['success_rate']:.3f} | {r['success_rate']:.3f} | "
                         f"{r['minus_eager']['success_rate']:+.3f} [{lo:+.3f}, {hi:+.3f}] | "
                         f"{r['same_outcome_tests']} | {r['same_path_tests']} |")
    lines += ["", f"passed: {result['passed']} (actions within {result['tolerance']:g} on every step, and every "
              "success interval holding 0)"]
    return lines


@entry
def main(cfg, raw) -> None:
    run = Path(cfg.run_dir or "")
    if not cfg.run_dir or not run.is_dir():
        raise ConfigError(f"run_dir={cfg.run_dir!r} is invalid: allowed an existing run directory")
    stage = DEFAULT_STAGE if cfg.stage == "pipeline" else cfg.stage
    spec_of(cfg.controller)  # registers a plugin controller the command line names (its train_<name> stage)
    if not cfg.check:
        print(export_one(cfg, run, stage))
    elif not check_runs(cfg, run, stage)["passed"]:
        raise RunStopped(f"the closed-loop check of {stage} failed: see closed_loop_{stage}.md")


if __name__ == "__main__":
    main()
