"""One row per evaluated run directory: the obstacle-aware row, its paired differences and R2's contact split.

    python experiments/compare_runs.py results/fp_sampling results/fp_rounds4 results/paper

Reads each directory's ``metrics.json`` (written by ``evaluate.py``) and prints a markdown table: what each
fictitious-play variant bought, in the terms issue "make R2 learn" is judged by. A difference the run did not
evaluate (say, no single player) is shown as "-".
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


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="evaluated run directories (each with metrics.json)")
    runs = parser.parse_args(argv).runs
    for run in runs:
        if not (run / "metrics.json").is_file():
            parser.error(f"{run} is invalid: allowed a directory with the metrics.json of evaluate.py")
    print("| run | success | velocity (m/s) | time per goal (s) | success minus R2 neutral | minus single player | "
          "minus damped single player | head u2: f1 < 0 / f1 > 0 (split) | tests |")
    print("|---" * 9 + "|")
    for run in runs:
        print(row(run))


if __name__ == "__main__":
    main(sys.argv[1:])
