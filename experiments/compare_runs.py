"""One row per evaluated run directory: the obstacle-aware row, its paired differences and R2's contact split.

    python experiments/compare_runs.py results/fp_sampling results/fp_rounds4 results/paper
    python experiments/compare_runs.py --training results/paper
    python experiments/compare_runs.py --seeds results/paper

Reads each directory's ``metrics.json`` (written by ``evaluate.py``) and prints a markdown table: what each
fictitious-play variant bought, in the terms issue "make R2 learn" is judged by. A difference the run did not
evaluate (say, no single player) is shown as "-". With ``--training``, the training side instead, per seed
directory: where Fig. 8's curves end (``fig8_fictitious_play.json``) and Algorithm 1's V^i
(``fictitious_play/fictitious_play.json``). With ``--seeds``, every controller's success rate per seed.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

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


def training_lines(run: Path) -> list[str]:
    """Fig. 8's curve ends as a table, then one line of V^i per seed directory of ``run``."""
    seeds = sorted(p for p in run.glob("seed*") if (p / "fig8_fictitious_play.json").is_file())
    lines = ["| Fig. 8, expected episode reward where the curves end (last 100k env steps; +- standard error) "
             "| fictitious play | single player | difference |", "|---" * 4 + "|"]
    for seed in seeds:
        ends = json.loads((seed / "fig8_fictitious_play.json").read_text())
        fp, sp, diff = (ends[k] for k in ("fictitious_play", "single_player", "fictitious_play_minus_single_player"))
        start, end = fp["window_env_steps"]
        lines.append(f"| {seed.name} (env steps {int(start)}-{int(end)}) | {fp['mean']:.1f} +- {fp['sem']:.1f} | "
                     f"{sp['mean']:.1f} +- {sp['sem']:.1f} | {diff['mean']:+.1f} +- {diff['sem']:.1f} |")
    lines.append("")
    for seed in seeds:
        summary = json.loads((seed / "fictitious_play" / "fictitious_play.json").read_text())
        values = ", ".join(f"{v:.1f} +- {e:.1f}" for v, e in zip(summary["V"], summary["V_sem"]))
        lines.append(f"- {seed.name}: V = {values}; converged {summary['converged']}, {summary['frames']:,} env steps")
    return lines


def seed_lines(run: Path) -> list[str]:
    """Every evaluated controller's success rate per seed and its standard deviation across seeds."""
    controllers = json.loads((run / "metrics.json").read_text())["controllers"]
    seeds = sorted(next(iter(controllers.values()))["seeds"])
    lines = ["| Success rate per seed | " + " | ".join(s.replace("seed", "seed ") for s in seeds) + " | std |",
             "|---" * (len(seeds) + 2) + "|"]
    for name, c in controllers.items():
        cells = [f"{c['seeds'][s]['success_rate']:.2f}" for s in seeds] + [f"{c['std_across_seeds']['success_rate']:.3f}"]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="evaluated run directories (each with metrics.json)")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--training", action="store_true",
                      help="per seed: Fig. 8's curve ends and Algorithm 1's V^i instead of the evaluation table")
    mode.add_argument("--seeds", action="store_true", help="every controller's success rate per seed instead")
    args = parser.parse_args(argv)
    runs = args.runs
    for run in runs:
        if not (run / "metrics.json").is_file():
            parser.error(f"{run} is invalid: allowed a directory with the metrics.json of evaluate.py")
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
