"""Robustness map: every evaluated row of a run (Table I and its ablations) on the same seeded test tasks in a grid
of worlds, pneumatic lag x snake-post friction, with the networks trained in the nominal world.

    python experiments/robustness.py run_dir=results/paper tests=50 seed=0 out=results/robustness/paper
    python experiments/robustness.py run_dir=RUN grid=smoke tests=2 out=OUT                 # 2 x 2 worlds
    python experiments/robustness.py run_dir=RUN grid.lag=[0.08,0.3] grid.friction=[0.3] out=OUT

A cell is the test scenario (with the command line's ``env.*`` overrides, as experiments/evaluate.py builds it)
with only ``env.robot.pneumatics.lag`` and ``env.robot.shell_friction`` set to the cell's values: the posts carry
friction 0 and MuJoCo takes the larger coefficient of two geoms, so the shell's coefficient is the friction of
every contact between a rigid body and a post, while the silicone links keep theirs (docs/robustness.md says why
this is the axis). Each cell is one :func:`~snakerl.evaluation.runner.evaluate_run` (the rows' metrics with 95%
intervals and the runner's paired differences on the same tasks), written to ``<out>/<cell>/``; ``<out>`` gets
``metrics.json`` and ``table.md`` folding the cells (with each cell's wall and CPU seconds), ``success.png`` (a
success-rate heatmap per row) and ``paired.png`` (the paired success differences of ``HEATMAP_PAIRS``).

A map killed part way resumes: the same command keeps each cell whose ``cell.json`` holds the same key (the
settings but ``out``, ``run_dir``, ``versus``, ``env.num_threads`` and the grid, the cell's world and the bytes of
every network under the run directory and under ``versus``) and evaluates the others; each cell records the commit
that evaluated it. ``versus=RUN`` compares another run's paper rows in every cell, task by task
(docs/evaluation.md).
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from dataclasses import asdict, replace
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from snakerl.cli import entry, env_chosen, run_and_out, scenario_envs  # noqa: E402
from snakerl.config import EnvConfig  # noqa: E402
from snakerl.evaluation.metrics import COLUMNS, METRICS, _cell  # noqa: E402
from snakerl.evaluation.runner import evaluate_run  # noqa: E402
from snakerl.machine import fingerprint  # noqa: E402
from snakerl.training.checkpoint import write_text_atomic  # noqa: E402
from snakerl.training.loop import CHECKPOINT, git_commit  # noqa: E402
from snakerl.training.rundir import flatten  # noqa: E402

AXES = {"lag": "env.robot.pneumatics.lag", "friction": "env.robot.shell_friction"}
HEATMAP_PAIRS = ("aware_minus_free", "aware_minus_vanilla", "aware_minus_single_player", "aware_minus_r2_neutral")
MEASURE = "success_rate"  # what the heatmaps show
DPI = 110
CELL_RECORD = "cell.json"  # beside a cell's metrics.json: its key, commit and time, for a resumed map
# not what a cell's numbers are: where they go, how many threads step the physics, the grid (the world is in the key)
NOT_IN_KEY = ("out", "run_dir", "versus", "env.num_threads", "grid.")
log = logging.getLogger(__name__)


def cell_env(env_cfg: EnvConfig, lag: float, friction: float) -> EnvConfig:
    """``env_cfg`` in the world of one cell: only the pneumatic lag and the shell's friction changed."""
    robot = env_cfg.robot
    return replace(env_cfg, robot=replace(robot, shell_friction=friction,
                                          pneumatics=replace(robot.pneumatics, lag=lag)))


def cell_name(lag: float, friction: float) -> str:
    return f"lag{lag:g}_mu{friction:g}"


def cell_key(cfg, world: EnvConfig, run_dir: Path) -> str:
    """What a cell's numbers depend on, hashed: the settings (but ``NOT_IN_KEY``), the cell's world and the bytes
    of every network under ``run_dir`` and under ``versus`` (checkpoints aside)."""
    settings = {k: v for k, v in flatten(asdict(cfg)).items() if not k.startswith(NOT_IN_KEY)}
    roots = {"": run_dir, **({"versus/": Path(cfg.versus)} if cfg.versus else {})}
    networks = {f"{prefix}{p.relative_to(root)}": hashlib.sha256(p.read_bytes()).hexdigest()
                for prefix, root in roots.items() for p in sorted(root.rglob("*.pt")) if p.name != CHECKPOINT}
    what = {"settings": settings, "world": flatten(asdict(world)), "networks": networks}
    return hashlib.sha256(json.dumps(what, sort_keys=True, default=str).encode()).hexdigest()


def evaluate_cell(cfg, world: EnvConfig, run_dir: Path, cell_dir: Path, lag: float, friction: float) -> dict:
    """One cell: kept from an earlier map where its record holds the same key, else evaluated and recorded."""
    key, record = cell_key(cfg, world, run_dir), cell_dir / CELL_RECORD
    if record.is_file() and (cell_dir / "metrics.json").is_file():
        kept = json.loads(record.read_text())
        if kept.get("key") == key:
            log.info("cell %s kept from the map that evaluated it at %s (same key)", cell_dir.name, kept["commit"])
            return {"lag": lag, "friction": friction, "metrics": json.loads((cell_dir / "metrics.json").read_text()),
                    **{k: kept[k] for k in ("wall_s", "cpu_s", "commit")}}
    wall, cpu = time.perf_counter(), time.process_time()
    metrics = evaluate_run(replace(cfg, out=str(cell_dir)), world, run_dir)
    done = {"wall_s": round(time.perf_counter() - wall, 1), "cpu_s": round(time.process_time() - cpu, 1),
            "commit": git_commit()}
    log.info("cell %s took %.0f s (%.0f s of CPU)", cell_dir.name, done["wall_s"], done["cpu_s"])
    write_text_atomic(json.dumps({"key": key, **done}, indent=2), record)
    return {"lag": lag, "friction": friction, "metrics": metrics, **done}


def fold(cells: list[dict], env_cfg: EnvConfig) -> dict:
    """The map's metrics.json: the grid, the nominal world and each cell's rows and paired differences."""
    first = cells[0]["metrics"]
    return {"axes": AXES, "nominal": {"lag": env_cfg.robot.pneumatics.lag, "friction": env_cfg.robot.shell_friction},
            "tests": first["tests"], "seed": first["seed"], "runs": first["runs"], "scenario": first["scenario"],
            "cells": [{"lag": c["lag"], "friction": c["friction"], "dir": cell_name(c["lag"], c["friction"]),
                       "controllers": {name: {k: m[k] for k in (*METRICS, "ci95", "tests", "failures")}
                                       for name, m in c["metrics"]["controllers"].items()},
                       "paired": c["metrics"]["paired"], "wall_s": c["wall_s"], "cpu_s": c["cpu_s"],
                       "commit": c["commit"]} for c in cells],
            "machine": fingerprint()}


def grid_values(folded: dict, lags: list[float], frictions: list[float], pick) -> np.ndarray:
    """[lag, friction, 3] array of ``pick(cell)``'s (value, low, high); nan where it gives None."""
    by_world = {(c["lag"], c["friction"]): c for c in folded["cells"]}
    return np.array([[pick(by_world[(lag, mu)]) or (np.nan,) * 3 for mu in frictions] for lag in lags], dtype=float)


def names_in(folded: dict, block: str) -> list[str]:
    """The rows (``block="controllers"``) or paired differences (``"paired"``) any cell has, in the order met."""
    return list(dict.fromkeys(name for c in folded["cells"] for name in c[block]))


def reading(name: str, block: str):
    """``pick(cell)`` for :func:`heatmaps`: (success, low, high) of row or paired difference ``name``, or None."""
    def pick(cell):
        m = cell[block].get(name)
        return None if m is None else (m[MEASURE], *m["ci95"][MEASURE])
    return pick


def table(folded: dict, lags: list[float], frictions: list[float]) -> str:
    nominal = folded["nominal"]
    lines = [f"Robustness map: {folded['tests']} tasks per cell and row ({folded['scenario']}), seed {folded['seed']}"
             + (f", mean over {len(folded['runs'])} runs (paired differences: their tests pooled)"
                if len(folded["runs"]) > 1 else "")
             + f"; rows: lag `{AXES['lag']}` (s), columns: snake-post friction `{AXES['friction']}`; nominal world "
             f"lag {nominal['lag']:g}, friction {nominal['friction']:g} (experiments/robustness.py, "
             "docs/robustness.md)", ""]
    header = "| lag \\ friction | " + " | ".join(f"{mu:g}" for mu in frictions) + " |"
    rule = "|---" * (len(frictions) + 1) + "|"
    titles = {"controllers": f"{COLUMNS[MEASURE]}, {{}} (95% interval over tests):",
              "paired": f"Paired difference in {COLUMNS[MEASURE].lower()}, {{}} (95% paired bootstrap interval, same "
                        "tasks):"}
    for block, title in titles.items():
        for name in names_in(folded, block):
            values = grid_values(folded, lags, frictions, reading(name, block))
            lines += [title.format(name), "", header, rule]
            lines += [f"| {lag:g} | " + " | ".join(_cell(v[0], list(v[1:])) for v in row) + " |"
                      for lag, row in zip(lags, values)]
            lines.append("")
    return "\n".join(lines)


def heatmaps(folded: dict, lags: list[float], frictions: list[float], panels: dict[str, object], out: Path,
             title: str, diverging: bool) -> None:
    """One heatmap per panel (``panels``: title -> ``pick(cell)``), lag down and friction across, the value and
    its interval written in each cell and the nominal world outlined."""
    columns = min(len(panels), 4)
    rows = -(-len(panels) // columns)
    size = (1.1 * len(frictions) * columns + 1.5, 0.8 * len(lags) * rows + 1.2)
    fig, axes = plt.subplots(rows, columns, figsize=size, squeeze=False, constrained_layout=True)
    nominal = folded["nominal"]
    for ax in axes.flat[len(panels):]:
        ax.axis("off")
    arrays = {name: np.moveaxis(grid_values(folded, lags, frictions, pick), -1, 0) for name, pick in panels.items()}
    if diverging:  # one scale for every panel, symmetric about 0
        bound = max(0.1, max(float(np.nanmax(np.abs(a[0]), initial=0.0)) for a in arrays.values()))
        norm = dict(cmap="RdBu", vmin=-bound, vmax=bound)
    else:
        norm = dict(cmap="viridis", vmin=0.0, vmax=1.0)
    for ax, (name, (value, low, high)) in zip(axes.flat, arrays.items()):
        image = ax.imshow(value, aspect="auto", **norm)
        for i, j in np.ndindex(value.shape):
            text = "-" if np.isnan(value[i, j]) else f"{value[i, j]:.2f}\n[{low[i, j]:.2f}, {high[i, j]:.2f}]"
            ax.text(j, i, text, ha="center", va="center", fontsize=7,
                    color="white" if (abs(value[i, j]) > 0.6 * norm["vmax"] if diverging else value[i, j] < 0.5)
                    else "black")
        if nominal["lag"] in lags and nominal["friction"] in frictions:
            ax.add_patch(plt.Rectangle((frictions.index(nominal["friction"]) - 0.5, lags.index(nominal["lag"]) - 0.5),
                                       1, 1, fill=False, edgecolor="red", linewidth=2))
        ax.set_xticks(range(len(frictions)), [f"{mu:g}" for mu in frictions])
        ax.set_yticks(range(len(lags)), [f"{lag:g}" for lag in lags])
        ax.set_xlabel("snake-post friction (shell)")
        ax.set_ylabel("pneumatic lag (s)")
        ax.set_title(name, fontsize=9)
    fig.colorbar(image, ax=axes, shrink=0.8)
    fig.suptitle(f"{title}: {folded['tests']} tasks per cell, seed {folded['seed']}, red: nominal world", fontsize=10)
    fig.savefig(out, dpi=DPI)
    plt.close(fig)


@entry
def main(cfg, raw):
    run_dir, out = run_and_out(cfg, "map", sweeps=True)
    env_cfg = cfg.env if env_chosen() else scenario_envs(cfg)["test"]
    lags, frictions = list(cfg.grid.lag), list(cfg.grid.friction)
    cells = [evaluate_cell(cfg, cell_env(env_cfg, lag, friction), run_dir, out / cell_name(lag, friction),
                           lag, friction) for lag in lags for friction in frictions]
    folded = fold(cells, env_cfg)
    write_text_atomic(json.dumps(folded, indent=2), out / "metrics.json")
    write_text_atomic(table(folded, lags, frictions), out / "table.md")
    rows = {name: reading(name, "controllers") for name in names_in(folded, "controllers")}
    heatmaps(folded, lags, frictions, rows, out / "success.png", "Success rate", diverging=False)
    pairs = [label for label in HEATMAP_PAIRS if label in names_in(folded, "paired")]
    if pairs:
        heatmaps(folded, lags, frictions, {label: reading(label, "paired") for label in pairs}, out / "paired.png",
                 "Paired difference in success rate", diverging=True)
    print((out / "table.md").read_text(), end="")


if __name__ == "__main__":
    main()
