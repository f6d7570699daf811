"""Stepping speed under two MuJoCo versions: experiments/bench/env_speed.py's env-vs-raw-physics measurement run by two
interpreters (one venv per version) in interleaved pairs, A then B, ``--pairs`` times (issue 27).

Each run is ``env_speed.py --num-envs N --threads 1 --skip train eval`` (the train scenario); its last stdout line,
the JSON summary, is saved as ``OUT/bench_<pair>_<mujoco version>.json``. Per pair the ratio B / A of the
paired (median-over-steps) env steps/s and raw physics steps/s, and of env_speed.py's best-of-blocks figures, go
to ``OUT/bench_pairs.json`` with the machine. The machine is shared: the per-pair ratios and their median are
the figures to read; the best-of-block figures are kept beside them.

    python experiments/bench/engine_speed.py .venv40/bin/python .venv41/bin/python --out results/bench/engine
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent.parent


def lscpu_model() -> str:
    out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
    return next((line.split(":", 1)[1].strip() for line in out.splitlines() if line.startswith("Model name")), "")


def version(python: str) -> str:
    return subprocess.run([python, "-c", "import mujoco; print(mujoco.__version__)"], capture_output=True,
                          text=True, check=True).stdout.strip()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("python_a", help="interpreter of the baseline (e.g. .venv40/bin/python)")
    parser.add_argument("python_b", help="interpreter of the candidate (e.g. .venv41/bin/python)")
    parser.add_argument("--pairs", type=int, default=3)
    parser.add_argument("--num-envs", type=int, default=32)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", default="results/bench/engine")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    bench_args = ["experiments/bench/env_speed.py", "--num-envs", str(args.num_envs), "--threads", str(args.threads),
                  "--steps", str(args.steps), "--repeats", str(args.repeats), "--skip", "train", "eval"]
    versions = {p: version(p) for p in (args.python_a, args.python_b)}
    n = str(args.num_envs)
    pairs = []
    for i in range(args.pairs):
        runs = {}
        for python in (args.python_a, args.python_b):
            start = time.time()
            proc = subprocess.run([python, *bench_args], cwd=ROOT, capture_output=True, text=True, check=True)
            summary = json.loads(proc.stdout.strip().splitlines()[-1])
            summary["wall_s"] = round(time.time() - start, 1)
            path = out / f"bench_{i}_{versions[python]}.json"
            path.write_text(json.dumps(summary, indent=2) + "\n")
            runs[python] = summary
            r = summary["num_envs"][n]
            print(f"pair {i} mujoco {versions[python]}: env {r['env_steps_per_s']} raw {r['raw_steps_per_s']} "
                  f"steps/s (load {summary['load_avg_1min_at_start']} -> {summary['load_avg_1min']})", flush=True)
        a, b = runs[args.python_a]["num_envs"][n], runs[args.python_b]["num_envs"][n]
        pairs.append({
            "pair": i,
            "files": [str(out / f"bench_{i}_{versions[p]}.json") for p in (args.python_a, args.python_b)],
            "env_steps_per_s": [a["env_steps_per_s"], b["env_steps_per_s"]],
            "raw_steps_per_s": [a["raw_steps_per_s"], b["raw_steps_per_s"]],
            "ratio_env_steps": round(b["env_steps_per_s"] / a["env_steps_per_s"], 3),
            "ratio_raw_steps": round(b["raw_steps_per_s"] / a["raw_steps_per_s"], 3),
            "block_ratio_env_steps": round(b["block"]["env_steps_per_s"] / a["block"]["env_steps_per_s"], 3),
            "block_ratio_raw_steps": round(b["block"]["raw_steps_per_s"] / a["block"]["raw_steps_per_s"], 3),
            "env_share_of_physics": [a["ratio"], b["ratio"]],
            "load_avg_1min": [[runs[p]["load_avg_1min_at_start"], runs[p]["load_avg_1min"]]
                              for p in (args.python_a, args.python_b)],
        })
    keys = ("ratio_env_steps", "ratio_raw_steps", "block_ratio_env_steps", "block_ratio_raw_steps")
    result = {
        "what": f"mujoco {versions[args.python_b]} / {versions[args.python_a]}: train scenario, "
                f"{args.num_envs} snakes, {args.threads} MuJoCo thread(s), interleaved pairs (A then B)",
        "commands": [f"{p} {' '.join(bench_args)}" for p in (args.python_a, args.python_b)],
        "driver": " ".join([Path(sys.executable).name, *sys.argv]),
        "mujoco": {"a": versions[args.python_a], "b": versions[args.python_b]},
        "machine": {"lscpu_model_name": lscpu_model(), "cpu_count": os.cpu_count(),
                    "fingerprint_a": runs[args.python_a]["machine"], "fingerprint_b": runs[args.python_b]["machine"]},
        "note": "shared machine: read the per-pair ratios of the paired (median-over-steps) figures and their "
                "median; best-of-block ratios are kept for comparison",
        "pairs": pairs,
        "median_over_pairs": {k: round(float(np.median([p[k] for p in pairs])), 3) for k in keys},
        "min_over_pairs": {k: min(p[k] for p in pairs) for k in keys},
        "max_over_pairs": {k: max(p[k] for p in pairs) for k in keys},
    }
    (out / "bench_pairs.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result["median_over_pairs"]))


if __name__ == "__main__":
    main()
