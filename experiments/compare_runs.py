"""One row per evaluated run directory: the obstacle-aware row, its paired differences and R2's contact split.

    python experiments/compare_runs.py results/fp_sampling results/fp_rounds4 results/paper
    python experiments/compare_runs.py --training results/paper
    python experiments/compare_runs.py --seeds results/paper
    python experiments/compare_runs.py --spread results/paper results/extra_seeds
    python experiments/compare_runs.py --pretrain results/paper results/c1_floor
    python experiments/compare_runs.py --maps results/robustness/robust results/robustness/paper

Reads each directory's ``metrics.json`` (written by ``evaluate.py``) and prints a markdown table: what each
fictitious-play variant bought, in the terms issue "make R2 learn" is judged by. A difference the run did not
evaluate (say, no single player) is shown as "-". With ``--training``, the training side instead, per seed
directory: where Fig. 8's curves end (``fig8_fictitious_play.json``), the share of training tasks that failed
there and Algorithm 1's V^i (``fictitious_play/fictitious_play.json``). With ``--seeds``, every controller's
success rate per seed. With ``--spread``, every training seed of the runs given in one table, with the mean
across seeds and its standard error. With ``--pretrain``, where each seed's C1 pretraining ended
(``pretrain/curves.csv``; no evaluation needed): reward, speed and option use over the last 100k env steps, and
when the curriculum reached its last accepting radius. With ``--maps``, two robustness maps (``robustness.py``'s
metrics.json) cell by cell: the obstacle-aware pair's success in each, their difference (not paired: other
networks, the same seeded tasks), each map's worst cell, and the first map's paired differences of the pair against
the obstacle-free C1 and vanilla PPO with the cells where the interval lies above 0.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np


AWARE = "obstacle_aware_ppoc_cpg"
DIFFERENCES = ("aware_minus_r2_neutral", "aware_minus_single_player", "aware_minus_single_player_damped")


def row(run: Path) -> str:
    metrics = json.loads((run / "metrics.json").read_text())
    aware = metrics["controllers"][AWARE]
    cells = [f"`{run}`", f"{aware['success_rate']:.3f}", f"{aware['avg_linear_velocity']:.3f}",
             f"{aware['avg_time_per_goal']:.1f}"]
    for name in DIFFERENCES:
        d = metrics["paired"].get(name)
        cells.append("-" if d is None else
                     f"{d['success_rate']:+.3f} [{d['ci95']['success_rate'][0]:+.3f}, {d['ci95']['success_rate'][1]:+.3f}]")
    u2 = metrics["r2_response"]["head_u2"]
    cells.append(f"{u2['f1_neg']:.3f} / {u2['f1_pos']:.3f} ({u2['f1_neg'] - u2['f1_pos']:+.3f})")
    cells.append(str(aware["tests"]))
    return "| " + " | ".join(cells) + " |"


def failed_share(curves: Path, window: int = 100_000) -> tuple[float, int] | None:
    """(share of the tasks ended by starvation or missing, tasks ended) over a stage's last ``window`` env steps of
    training, from ``curves.csv``'s per-batch success rate and tasks ended; None without the file."""
    if not curves.is_file():
        return None
    rows = list(csv.DictReader(curves.open()))
    rows = [r for r in rows if float(r["frames"]) > float(rows[-1]["frames"]) - window]
    ended = np.array([float(r["tasks_ended"]) for r in rows])
    success = np.array([float(r["success_rate"] or 0.0) for r in rows])
    return float(((1.0 - success) * ended).sum() / max(ended.sum(), 1.0)), int(ended.sum())


def training_lines(run: Path) -> list[str]:
    """Fig. 8's curve ends as a table, then one line of V^i per seed directory of ``run`` (``run`` itself where it
    is one run, e.g. a probe)."""
    seeds = [run] if (run / "fig8_fictitious_play.json").is_file() else \
        sorted(p for p in run.glob("seed*") if (p / "fig8_fictitious_play.json").is_file())
    lines = ["| Fig. 8, expected episode reward where the curves end (last 100k env steps; +- standard error) "
             "| fictitious play | single player | difference | single player in its frozen evaluation phase |",
             "|---" * 5 + "|"]
    for seed in seeds:
        ends = json.loads((seed / "fig8_fictitious_play.json").read_text())
        fp = ends["fictitious_play"]
        start, end = fp["window_env_steps"]
        cells = [f"{seed.name} (env steps {int(start)}-{int(end)})", f"{fp['mean']:.1f} +- {fp['sem']:.1f}"]
        for key, sign in (("single_player", ""), ("fictitious_play_minus_single_player", "+"),
                          ("single_player_evaluation_phase", "")):  # absent where no single player was trained
            cells.append(f"{ends[key]['mean']:{sign}.1f} +- {ends[key]['sem']:.1f}" if key in ends else "-")
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "| failed share of the training tasks ended in the last 100k env steps | fictitious play | single player |",
              "|---|---|---|"]
    for seed in seeds:
        shares = [failed_share(seed / stage / "curves.csv") for stage in ("fictitious_play", "single_player")]
        lines.append(f"| {seed.name} | " + " | ".join("-" if s is None else f"{s[0]:.3f} ({s[1]} tasks)"
                                                       for s in shares) + " |")
    lines.append("")
    for seed in seeds:
        summary = json.loads((seed / "fictitious_play" / "fictitious_play.json").read_text())
        values = ", ".join(f"{v:.1f} +- {e:.1f}" for v, e in zip(summary["V"], summary["V_sem"]))
        lines.append(f"- {seed.name}: V = {values}; converged {summary['converged']}, {summary['frames']:,} env steps")
    return lines


def seed_lines(run: Path) -> list[str]:
    """Every evaluated controller's success rate per seed and its standard deviation across seeds, then R2's
    head-link split per seed (the pooled one weighs each seed by its contact steps)."""
    metrics = json.loads((run / "metrics.json").read_text())
    controllers = metrics["controllers"]
    seeds = sorted(next(iter(controllers.values()))["seeds"])
    lines = ["| Success rate per seed | " + " | ".join(s.replace("seed", "seed ") for s in seeds) + " | std |",
             "|---" * (len(seeds) + 2) + "|"]
    for name, c in controllers.items():
        cells = [f"{c['seeds'][s]['success_rate']:.2f}" for s in seeds] + [f"{c['std_across_seeds']['success_rate']:.3f}"]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    splits = []
    for s in seeds:
        u2 = (metrics.get("r2_response_by_run") or {}).get(s, {}).get("head_u2")
        splits.append(f"{u2['f1_neg'] - u2['f1_pos']:+.3f}" if u2 else "-")
    lines.append("| head u2 split, f1 < 0 minus f1 > 0 | " + " | ".join(splits) + " | |")
    return lines


def _cell(value: float, signed: bool, digits: int = 2) -> str:
    return "-" if np.isnan(value) else f"{value:{'+' if signed else ''}.{digits}f}"


SPREAD_COLUMNS = (("pair", AWARE), ("R2 held at 0.5", "obstacle_aware_r2_neutral"),
                  ("single player", "single_player_ppoc_cpg"), ("obstacle-free C1", "obstacle_free_ppoc_cpg"),
                  ("vanilla PPO", "vanilla_ppo"))


def spread_lines(runs: list[Path]) -> list[str]:
    """Every training seed of the runs given (each evaluated on the same tasks), one row each: the controllers'
    success rates and the pair's lead over R2 held at 0.5 and over the single player; then the mean over the
    seeds, its standard error across them and their range. How far apart training seeds put R2's share, which
    the pooled paired intervals (over tasks, the seeds fixed) do not say."""
    header = [name for name, _ in SPREAD_COLUMNS] + ["pair minus R2 held at 0.5", "pair minus single player"]
    signed = [i >= len(SPREAD_COLUMNS) for i in range(len(header))]  # the two differences
    lines = ["| seed | " + " | ".join(header) + " |", "|---" * (len(header) + 1) + "|"]
    values: list[list[float]] = []
    for run in runs:
        controllers = json.loads((run / "metrics.json").read_text())["controllers"]
        for seed in sorted(controllers[AWARE]["seeds"]):
            rates = [controllers[key]["seeds"][seed]["success_rate"] if key in controllers else np.nan
                     for _, key in SPREAD_COLUMNS]
            rates += [rates[0] - rates[1], rates[0] - rates[2]]
            values.append(rates)
            lines.append(f"| `{run}` {seed} | " + " | ".join(map(_cell, rates, signed)) + " |")
    table = np.array(values)
    columns = [c[~np.isnan(c)] for c in table.T]  # a controller a run lacks counts only the seeds that have it
    counts = "/".join(map(str, sorted({len(c) for c in columns})))
    summaries = (("mean", lambda c, sign: _cell(c.mean(), sign, digits=3)),
                 ("standard error across seeds", lambda c, sign: _cell(c.std(ddof=1) / np.sqrt(len(c)), False, 3)),
                 ("range", lambda c, sign: f"{_cell(c.min(), sign)} to {_cell(c.max(), sign)}"))
    for label, summary in summaries:
        cells = [summary(c, sign) if len(c) >= 2 else "-" for c, sign in zip(columns, signed)]
        lines.append(f"| {label} ({counts} seeds) | " + " | ".join(cells) + " |")
    return lines


def pretrain_lines(runs: list[Path]) -> list[str]:
    """One row per seed directory (or run) with a pretrain stage: where C1's pretraining curves end."""
    from snakerl.evaluation.plots import curve_end, read_history  # torch and MuJoCo: only this mode needs them

    lines = ["| pretraining | episode reward (last 100k env steps) | speed (m/s) | option use | switch rate | "
             "env steps to the last accepting radius |", "|---" * 6 + "|"]
    for run in runs:
        for seed in sorted(p.parent.parent for p in run.glob("**/pretrain/curves.csv")):
            history = read_history(seed / "pretrain")
            if not history:
                continue
            end = history[-1]["frames"]
            last = [r for r in history if r["frames"] > end - 100_000]
            end_reward = curve_end(history, end, 100_000)
            options = sorted(k for k in history[-1] if k.startswith("option_usage/"))
            use = " / ".join(f"{np.nanmean([r.get(k, np.nan) for r in last]):.2f}" for k in options)
            switch = [r["option_switch_rate"] for r in last if not np.isnan(r.get("option_switch_rate", np.nan))]
            top = max(r["level"] for r in history)
            reached = next(int(r["frames"]) for r in history if r["level"] == top)
            lines.append(f"| `{seed}` | {end_reward['mean']:.1f} +- {end_reward['sem']:.1f} | "
                         f"{np.mean([r['speed'] for r in last]):.3f} | {use} | "
                         f"{f'{np.mean(switch):.3f}' if switch else '-'} | {reached:,} (level {int(top)}) |")
    return lines


def _rate(m: dict | None) -> str:
    if m is None:
        return "-"
    low, high = m["ci95"]["success_rate"]
    return f"{m['success_rate']:+.3f} [{low:+.3f}, {high:+.3f}]" if min(low, high) < 0 else \
        f"{m['success_rate']:.3f} [{low:.3f}, {high:.3f}]"


def map_lines(maps: list[Path]) -> list[str]:
    """Two robustness maps, the first against the second, cell by cell (see the module's docstring)."""
    first, second = (json.loads((m / "metrics.json").read_text()) for m in maps)
    other = {(c["lag"], c["friction"]): c["controllers"] for c in second["cells"]}
    versus = ("aware_minus_free", "aware_minus_vanilla")
    lines = [f"| lag (s) | friction | pair, `{maps[0]}` | pair, `{maps[1]}` | difference | "
             + " | ".join(f"{label}, `{maps[0]}`" for label in versus) + " |", "|---" * 7 + "|"]
    above = dict.fromkeys(versus, 0)
    for cell in first["cells"]:
        a, b = cell["controllers"].get(AWARE), other.get((cell["lag"], cell["friction"]), {}).get(AWARE)
        cells = [f"{cell['lag']:g}", f"{cell['friction']:g}", _rate(a), _rate(b),
                 f"{a['success_rate'] - b['success_rate']:+.3f}" if a and b else "-"]
        for label in versus:
            d = cell["paired"].get(label)
            cells.append(_rate(d))
            above[label] += d is not None and d["ci95"]["success_rate"][0] > 0
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    worst = []
    for name, folded in zip(maps, (first, second)):
        rates = [(c["controllers"][AWARE]["success_rate"], c["lag"], c["friction"]) for c in folded["cells"]
                 if AWARE in c["controllers"]]
        worst.append(min(rates))
        lines.append(f"- `{name}`: worst cell {worst[-1][0]:.3f} (lag {worst[-1][1]:g} s, friction {worst[-1][2]:g}); "
                     f"{sum(r >= 0.90 for r, _, _ in rates)} of {len(rates)} cells at 0.90 or above")
    lines.append(f"- worst cells, first minus second: {worst[0][0] - worst[1][0]:+.3f}")
    lines += [f"- `{maps[0]}`: {label}'s interval above 0 in {above[label]} of {len(first['cells'])} cells"
              for label in versus]
    return lines


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path,
                        help="evaluated run directories (each with metrics.json), or two maps with --maps")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--training", action="store_true",
                      help="per seed: Fig. 8's curve ends and Algorithm 1's V^i instead of the evaluation table")
    mode.add_argument("--seeds", action="store_true", help="every controller's success rate per seed instead")
    mode.add_argument("--pretrain", action="store_true", help="where each seed's C1 pretraining ended instead")
    mode.add_argument("--spread", action="store_true",
                      help="every training seed of the runs given, with the mean and its standard error across seeds")
    mode.add_argument("--maps", action="store_true", help="two robustness maps, the first against the second")
    args = parser.parse_args(argv)
    runs = args.runs
    if args.maps:
        if len(runs) != 2 or not all((m / "metrics.json").is_file() and
                                     "cells" in json.loads((m / "metrics.json").read_text()) for m in runs):
            parser.error("--maps: allowed two directories written by experiments/robustness.py")
        print("\n".join(map_lines(runs)))
        return
    if args.pretrain:
        lines = pretrain_lines(runs)
        if len(lines) == 2:
            parser.error("no pretrain/curves.csv under the runs given: allowed run or seed directories with a "
                         "pretrain stage")
        print("\n".join(lines))
        return
    for run in runs:
        if not (run / "metrics.json").is_file():
            parser.error(f"{run} is invalid: allowed a directory with the metrics.json of evaluate.py")
    if args.seeds or args.spread:
        for run in runs:
            controllers = json.loads((run / "metrics.json").read_text()).get("controllers", {})
            if not all("seeds" in c for c in controllers.values()):
                parser.error(f"--{'seeds' if args.seeds else 'spread'}: {run} is one run (its metrics.json has no "
                             "per-seed rows): allowed a run directory of several seedS/ directories, evaluated together")
    if args.spread:
        print("\n".join(spread_lines(runs)))
        return
    if args.training or args.seeds:
        for run in runs:
            print("\n".join(training_lines(run) if args.training else seed_lines(run)))
        return
    print("| run | success | velocity (m/s) | time per goal (s) | success minus R2 neutral | minus single player | "
          "minus damped single player | head u2: f1 < 0 / f1 > 0 (split) | tests |")
    print("|---" * 9 + "|")
    for run in runs:
        print(row(run))


if __name__ == "__main__":
    main(sys.argv[1:])
