"""Table I under two MuJoCo versions on the same seeded tasks, paired per task (issue 27).

``run``: every controller (Table I's rows and its ablations) of every run under ``--run-dir`` on the seeded
test tasks, under whatever mujoco this interpreter imports, as Table I's command evaluates them
(``python experiments/evaluate.py run_dir=results/paper tests=100 seed=0 env.num_threads=2``); the per-test
records and R2's samples go to an .npz, nothing under ``--run-dir`` is written. With ``--check``, the Table I
metrics rebuilt from those records (as ``evaluate_run`` builds them) are compared key by key with a committed
``metrics.json`` (its ``readings.jam``, the jam readings retired from the core, aside).

``compare``: two such .npz files, B minus A per controller, the seeds' tasks pooled (the same tasks in both):
each Table I column's paired difference with a 95% paired bootstrap interval (``paired_difference``: each
resample draws task indices once for both), and how many tasks changed outcome; written as ``STEM.md`` and
``STEM.json``.

    .venv40/bin/python experiments/bench/engine_pairs.py run --out /tmp/eval40.npz --check results/paper/metrics.json
    .venv41/bin/python experiments/bench/engine_pairs.py run --out /tmp/eval41.npz
    python experiments/bench/engine_pairs.py slim /tmp/eval40.npz results/bench/engine/records_4.0.1.npz  # (and 4.1)
    python experiments/bench/engine_pairs.py compare results/bench/engine/records_4.0.1.npz \
        results/bench/engine/records_4.1.0.npz --stem results/bench/engine/mujoco_4.1_minus_4.0.1
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("RERUN_ANALYTICS", "0")

import numpy as np

BOOTSTRAP_SEED = 0
# What pins the CPU kernels to those of the machine that made results/paper (an AMD EPYC without AVX-512:
# torch AVX2, numpy X86_V3); on an AVX-512 machine, unset, torch's AVX-512 elementwise kernels change the last
# bits of the policies' actions and the draw (results/README.md, "Reproducing a number on another machine").
KERNEL_ENV = ("ATEN_CPU_CAPABILITY", "NPY_DISABLE_CPU_FEATURES", "MKL_ENABLE_INSTRUCTIONS", "OPENBLAS_CORETYPE")


def configs(run_dir: str, tests: int, seed: int, threads: int):
    """The Config and test-scenario EnvConfig that experiments/evaluate.py builds from its command line."""
    import snakerl

    cfg = snakerl.compose([f"run_dir={run_dir}", f"tests={tests}", f"seed={seed}", f"env.num_threads={threads}"])
    return cfg, snakerl.compose(["env=test", f"env.num_threads={threads}"]).env


def flatten(per_run: dict) -> dict[str, np.ndarray]:
    """{run: {controller: record}} as npz arrays ``run/controller/key`` (``.../readings/reading/key``)."""
    from snakerl.evaluation.metrics import PER_TEST

    out = {}
    for run, records in per_run.items():
        for name, rec in records.items():
            for key in PER_TEST:
                out[f"{run}/{name}/{key}"] = rec[key]
            for reading, r in rec.get("readings", {}).items():  # records made before the jam readings retired
                for key in PER_TEST:
                    if key in r:
                        out[f"{run}/{name}/readings/{reading}/{key}"] = r[key]
            if rec["r2"] is not None:
                out[f"{run}/{name}/r2"] = rec["r2"]
    return out


def unflatten(data) -> dict:
    per_run: dict = {}
    for key in data.files:
        if key == "meta":
            continue
        parts = key.split("/")
        run, name = parts[0], parts[1]
        rec = per_run.setdefault(run, {}).setdefault(name, {"readings": {}, "r2": None})
        if parts[2] == "readings":
            rec["readings"].setdefault(parts[3], {})[parts[4]] = data[key]
        elif parts[2] == "r2":
            rec["r2"] = data[key]
        else:
            rec[parts[2]] = data[key]
    return per_run


def table_metrics(per_run: dict, seed: int) -> dict:
    """``controllers``, ``paired`` and R2's response as ``evaluate_run`` builds them from the same records."""
    from snakerl.evaluation.metrics import r2_response
    from snakerl.evaluation.runner import PAIRED, pooled_difference, summarise_runs

    controllers = summarise_runs(per_run, seed)
    paired = {}
    for label, (a, b) in PAIRED.items():
        pairs = [(recs[a], recs[b]) for recs in per_run.values() if a in recs and b in recs]
        if pairs:
            paired[label] = pooled_difference(pairs, seed)
    aware = {run: recs["obstacle_aware_ppoc_cpg"]["r2"] for run, recs in per_run.items()
             if "obstacle_aware_ppoc_cpg" in recs}
    return {"controllers": controllers, "paired": paired,
            "r2_response": r2_response(np.concatenate(list(aware.values()))) if aware else None,
            "r2_response_by_run": {run: r2_response(s) for run, s in aware.items()}}


def differences(a, b, path: str = "") -> list[tuple[str, object, object]]:
    """Every leaf where the JSON values ``a`` and ``b`` differ (exactly)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += differences(a.get(k, "<missing>"), b.get(k, "<missing>"), f"{path}/{k}")
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in differences(x, y, f"{path}[{i}]")]
    return [] if a == b else [(path, a, b)]


def run(args) -> None:
    import torch

    from snakerl.evaluation.runner import ROWS, evaluate_one, row, run_dirs
    from snakerl.machine import fingerprint

    torch.set_num_threads(1)  # as snakerl.cli.entry sets it for experiments/evaluate.py
    cfg, env_cfg = configs(args.run_dir, args.tests, args.seed, args.threads)
    run_dir = Path(args.run_dir)
    rows = {name: row(name) for name in args.names or ROWS}
    runs = [r for r in run_dirs(run_dir) if not args.runs or r.name in args.runs]
    start = time.perf_counter()
    per_run = {}
    for r in runs:
        key = str(r.relative_to(run_dir)) if r != run_dir else "."
        per_run[key] = evaluate_one(cfg, env_cfg, r, args.tests, args.seed, rows)
        print(f"{key}: {sorted(per_run[key])} ({time.perf_counter() - start:.0f} s)", flush=True)
    meta = {"machine": fingerprint(), "run_dir": args.run_dir, "tests": args.tests, "seed": args.seed,
            "threads": args.threads, "runs": list(per_run),
            "kernel_env": {k: os.environ.get(k) for k in KERNEL_ENV}, "seconds": round(time.perf_counter() - start, 1)}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out, meta=np.array(json.dumps(meta)), **flatten(per_run))
    print(f"wrote {out}: {json.dumps(meta)}")
    if args.check:
        check(per_run, args.seed, Path(args.check), args.check_out)


def check(per_run: dict, seed: int, committed_path: Path, report: str | None) -> None:
    """Rebuilt metrics against a committed metrics.json: every differing leaf (per-seed rows when the run
    evaluated only some seeds or controllers)."""
    from snakerl.evaluation.metrics import summarise

    committed = json.loads(committed_path.read_text())
    for row in committed["controllers"].values():  # retired from the core: evaluation no longer replays them
        for block in (row, *row.get("seeds", {}).values()):
            block.get("readings", {}).pop("jam", None)
    mine = json.loads(json.dumps(table_metrics(per_run, seed)))
    keys = ("controllers", "paired", "r2_response", "r2_response_by_run")
    names = {n for recs in per_run.values() for n in recs}
    if list(committed.get("runs", [])) != list(per_run) or names != set(committed["controllers"]):
        # a subset: compare each evaluated seed's rows with the committed per-seed rows
        keys = ("controllers",)
        committed = {"controllers": {run: {n: committed["controllers"][n]["seeds"][run] for n in recs}
                                     for run, recs in per_run.items()}}
        mine = {"controllers": {run: {n: json.loads(json.dumps(summarise(rec, seed=seed))) for n, rec in recs.items()}
                                for run, recs in per_run.items()}}
    diffs = [d for k in keys for d in differences(committed.get(k), mine.get(k), k)]
    result = {"committed": str(committed_path), "identical": not diffs, "differing_leaves": len(diffs),
              "first_differences": [{"path": p, "committed": a, "rerun": b} for p, a, b in diffs[:40]]}
    print(json.dumps(result, indent=1))
    if report:
        Path(report).write_text(json.dumps(result, indent=2) + "\n")


def compare(args) -> None:
    from snakerl.evaluation.metrics import COLUMNS, METRICS, _metrics, paired_difference, pool_tests

    da, db = np.load(args.a), np.load(args.b)
    meta_a, meta_b = json.loads(str(da["meta"])), json.loads(str(db["meta"]))
    ra, rb = unflatten(da), unflatten(db)
    if list(ra) != list(rb) or meta_a["tests"] != meta_b["tests"] or meta_a["seed"] != meta_b["seed"]:
        raise SystemExit("the two files evaluated other runs or tasks")
    va, vb = meta_a["machine"]["packages"]["mujoco"], meta_b["machine"]["packages"]["mujoco"]
    rows = {}
    for name in [n for n in next(iter(ra.values())) if all(n in r for r in rb.values())]:
        a = pool_tests([ra[run][name] for run in ra])
        b = pool_tests([rb[run][name] for run in rb])
        diff = paired_difference(b, a, seed=BOOTSTRAP_SEED, keys=METRICS)
        everything = np.arange(a["success"].shape[0])
        rows[name] = {"a": _metrics(a, everything), "b": _metrics(b, everything), "b_minus_a": diff,
                      "excludes_zero": {k: bool(diff["ci95"][k][0] > 0 or diff["ci95"][k][1] < 0) for k in METRICS},
                      "tasks_success_changed": int((a["success"] != b["success"]).sum()),
                      "tasks_failure_changed": int((a["failure"] != b["failure"]).sum()),
                      "tasks_duration_changed": int((a["duration_s"] != b["duration_s"]).sum()),
                      "tests": int(a["success"].shape[0])}
    result = {"a": {"file": args.a, "mujoco": va, **meta_a}, "b": {"file": args.b, "mujoco": vb, **meta_b},
              "difference": f"mujoco {vb} minus {va}", "pooling": "each controller's seeds' tasks end to end",
              "bootstrap": {"resamples": 2000, "seed": BOOTSTRAP_SEED, "interval": "95% paired percentile"},
              "rows": rows}
    stem = Path(args.stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    (stem.parent / f"{stem.name}.json").write_text(json.dumps(result, indent=2) + "\n")
    cell = lambda v, ci: f"{v:+.3f} [{ci[0]:+.3f}, {ci[1]:+.3f}]" + (" *" if ci[0] > 0 or ci[1] < 0 else "")
    lines = [f"Table I rows, mujoco {vb} minus {va}: {meta_a['tests']} tasks per seed, evaluation seed "
             f"{meta_a['seed']}, runs {', '.join(ra)} pooled ({next(iter(rows.values()))['tests']} paired tasks per "
             f"row); 95% paired bootstrap intervals (2000 resamples, seed {BOOTSTRAP_SEED}); * marks an interval "
             "that excludes 0.", "",
             "| Controller | " + " | ".join(f"{COLUMNS[k]}: {va} / {vb}" for k in METRICS) + " |",
             "|---" * (len(METRICS) + 1) + "|"]
    for name, r in rows.items():
        lines.append(f"| {name} | " + " | ".join(f"{r['a'][k]:.3f} / {r['b'][k]:.3f}" for k in METRICS) + " |")
    lines += ["", "| Difference (" + f"{vb} - {va}) | " + " | ".join(COLUMNS[k] for k in METRICS)
              + " | tasks whose success / failure mode / duration changed |", "|---" * (len(METRICS) + 2) + "|"]
    for name, r in rows.items():
        d = r["b_minus_a"]
        lines.append(f"| {name} | " + " | ".join(cell(d[k], d["ci95"][k]) for k in METRICS)
                     + f" | {r['tasks_success_changed']} / {r['tasks_failure_changed']} / "
                       f"{r['tasks_duration_changed']} of {r['tests']} |")
    (stem.parent / f"{stem.name}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def slim(args) -> None:
    """An .npz of ``run`` less the other jam readings and R2's samples: what ``compare`` reads, small enough to
    commit."""
    data = np.load(args.full)
    np.savez_compressed(args.out, **{k: data[k] for k in data.files if "/readings/" not in k and not k.endswith("/r2")})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="mode", required=True)
    p = sub.add_parser("run", help="evaluate under this interpreter's mujoco, per-test records to an .npz")
    p.add_argument("--run-dir", default="results/paper")
    p.add_argument("--tests", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=2, help="env.num_threads")
    p.add_argument("--runs", nargs="*", help="only these seed directories (default: all)")
    p.add_argument("--names", nargs="*", help="only these controllers (default: all)")
    p.add_argument("--out", required=True, help=".npz to write (outside results/paper)")
    p.add_argument("--check", help="a committed metrics.json to compare the rebuilt metrics with")
    p.add_argument("--check-out", help="write the check's result (JSON) here")
    p.set_defaults(func=run)
    c = sub.add_parser("compare", help="B minus A per controller with paired bootstrap intervals")
    c.add_argument("a")
    c.add_argument("b")
    c.add_argument("--stem", required=True, help="output path without suffix (.md and .json are written)")
    c.set_defaults(func=compare)
    s = sub.add_parser("slim", help="copy an .npz of run without the other readings and R2's samples")
    s.add_argument("full")
    s.add_argument("out")
    s.set_defaults(func=slim)
    args = parser.parse_args()
    if args.mode == "run" and Path(args.out).resolve().is_relative_to(Path(args.run_dir).resolve()):
        raise SystemExit(f"--out {args.out} is inside --run-dir: refused")
    args.func(args)


if __name__ == "__main__":
    main()
