"""What R2 responds to: each link's tonic input u2 - 0.5 on triggered steps, fitted by least squares to the
signals R2 reads.

    python experiments/diagnostics/r2_features.py run_dir=results/paper tests=50 seed=8200 env.num_threads=1

The issue's reading of "R2 reacts to contact" is the head link's u2 split by the sign of the head's f1. A
regulator can also steer by other signals: the side of the nearest post before any contact, a contact on
another body, the body's own bend (a feedback on the gait). Here the obstacle-aware controller of each run
meets ``tests`` seeded test tasks (acting deterministically, as in evaluation); on every triggered step of a
still-running test, each link's u2 - 0.5 is fitted to: a constant, sin(bearing of the nearest post), the
contact vector tanh(f / contact_scale) of every body (both components), and the curvatures kappa (in units of
10 / m). ``r2_features.json`` / ``r2_features.md`` give, per run and link, the variance of u2 (``std``), the
share of it the whole fit explains (R^2) and the share each group explains alone. ``trigger`` counts when R2
acts at all: of the still-running steps, those triggered, and of these the ones with a contact anywhere on the
body (|f| > 0, which fires whatever the detection distance D) and the ones the distance alone fired.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


from snakerl.cli import entry, output_dir, scenario_envs, write_report
from snakerl.evaluation.runner import controller_policy, run_dirs, run_tests

CONTROLLER = "obstacle_aware_ppoc_cpg"
KAPPA_UNIT = 10.0


def triggered_samples(trace: list[dict], contact_scale: float) -> dict[str, np.ndarray]:
    """Stack the triggered, still-running steps of a ``run_tests`` trace into feature groups and the target."""
    rows = [(step["event"].reshape(-1) > 0.5) & step["active"] for step in trace]

    def take(key: str) -> np.ndarray:
        return np.concatenate([step[key][m] for step, m in zip(trace, rows)])

    bearing = take("nearest_obstacle")[:, 1:2]
    return {"u2": take("tonic_r2") - 0.5,
            "bearing": np.sin(bearing),
            "contact": np.tanh(take("contact_force") / contact_scale),
            "curvature": take("curvature") / KAPPA_UNIT}


def trigger_counts(trace: list[dict]) -> dict[str, int]:
    """Still-running steps of a ``run_tests`` trace, how many were triggered, and why (a contact or D alone)."""
    active = np.concatenate([step["active"] for step in trace])
    event = np.concatenate([step["event"].reshape(-1) > 0.5 for step in trace]) & active
    contact = np.concatenate([np.abs(step["contact_force"]).sum(axis=1) > 0 for step in trace]) & event
    return {"active": int(active.sum()), "triggered": int(event.sum()), "with_contact": int(contact.sum()),
            "distance_only": int((event & ~contact).sum())}


def explained(x: np.ndarray, y: np.ndarray) -> tuple[float, np.ndarray]:
    """R^2 of the least-squares fit of y on [1, x], and its coefficients."""
    design = np.concatenate((np.ones((len(y), 1)), x), axis=1)
    coef, *_ = np.linalg.lstsq(design, y, rcond=None)
    residual = y - design @ coef
    return float(1.0 - residual.var() / y.var()) if y.var() > 0 else 0.0, coef


def reflex_gain(policy) -> float | None:
    """The learned k of R2's ``ContactReflex`` (controller.r2_reflex_gain), None for an R2 without one."""
    gains = [float(p.detach()) for name, p in policy.named_parameters() if name.endswith(".gain")]
    return gains[0] if gains else None


def fit_run(samples: dict[str, np.ndarray]) -> dict:
    groups = ("bearing", "contact", "curvature")
    links = {}
    if len(samples["u2"]) < 2:  # no triggered step: nothing to fit
        return {"steps": int(len(samples["u2"])), "links": links}
    for link in range(samples["u2"].shape[1]):
        y = samples["u2"][:, link]
        r2_all, coef = explained(np.concatenate([samples[g] for g in groups], axis=1), y)
        links[f"link{link + 1}"] = {"std": float(y.std()), "mean": float(y.mean()), "r2_all": r2_all,
                                    "r2_alone": {g: explained(samples[g], y)[0] for g in groups},
                                    "coefficients": [float(c) for c in coef]}
    return {"steps": int(len(samples["u2"])), "links": links}


@entry
def main(cfg, raw):
    run_dir = Path(cfg.run_dir or "")
    env_cfg = scenario_envs(cfg)["test"]
    tests = cfg.tests or 50
    result = {"tests": tests, "seed": cfg.seed, "runs": {}}
    for run in run_dirs(run_dir):
        if not (run / "fictitious_play" / "r2.pt").exists():
            continue
        policy = controller_policy(CONTROLLER, cfg, env_cfg, run)
        record = run_tests(env_cfg, policy, tests, cfg.budget.eval_max_steps, cfg.seed, traces=tests)
        name = str(run.relative_to(run_dir)) if run != run_dir else "."
        result["runs"][name] = fit_run(triggered_samples(record["trace"], env_cfg.contact_scale)) | {
            "trigger": trigger_counts(record["trace"]), "reflex_gain": reflex_gain(policy)}
    out = output_dir("out", cfg.out) if cfg.out else run_dir
    lines = [f"What R2's u2 - 0.5 follows on triggered steps, {tests} test tasks, seed {cfg.seed} "
             "(experiments/r2_features.py): share of its variance explained", "",
             "| run | link | steps | std of u2 | whole fit | post's side alone | contacts alone | curvatures alone |",
             "|---|---|---|---|---|---|---|---|"]
    for name, block in result["runs"].items():
        for link, d in block["links"].items():
            alone = d["r2_alone"]
            lines.append(f"| {name} | {link} | {block['steps']} | {d['std']:.3f} | {d['r2_all']:.2f} | "
                         f"{alone['bearing']:.2f} | {alone['contact']:.2f} | {alone['curvature']:.2f} |")
    lines += ["", f"When R2 acts (detection distance D = {env_cfg.event.detection_distance} m): still-running steps, "
              "triggered steps, and of these the ones with a contact on the body or fired by D alone", "",
              "| run | running steps | triggered | with a contact | by D alone |", "|---|---|---|---|---|"]
    for name, block in result["runs"].items():
        t = block["trigger"]
        lines.append(f"| {name} | {t['active']} | {t['triggered']} ({t['triggered'] / max(t['active'], 1):.0%}) | "
                     f"{t['with_contact']} | {t['distance_only']} |")
    gains = {name: block["reflex_gain"] for name, block in result["runs"].items() if block["reflex_gain"] is not None}
    if gains:
        lines += ["", "Learned gain k of R2's head reflex k (-tanh f1) (`controller.r2_reflex_gain`): "
                  + ", ".join(f"{name} {k:+.3f}" for name, k in gains.items())]
    write_report(out, "r2_features", result, lines)


if __name__ == "__main__":
    main()
