"""The paper's figures from a run directory: Fig. 8 (learning process of fictitious play beside the single
player), Fig. 10 (navigation paths at several learning stages) and Fig. 11 (head-link actions around contact
events).

- :func:`plot_fictitious_play` reads the stages' learning curves (``curves.csv``, else the checkpoint's
  history); nothing is simulated.
- :func:`plot_navigation_paths` rolls the obstacle-aware controller of every fictitious-play snapshot
  (``fictitious_play/snapshots/<phase>``, in phase order) on the same seeded test task(s).
- :func:`plot_event_actions` rolls the final obstacle-aware controller on a few seeded test tasks and cuts
  ~6 s windows around an f1 < 0 contact, an f1 > 0 contact and a stretch without contact.
- :func:`make_figures` writes every figure a run (or each run of a sweep) has the stages for.

Rollouts use :func:`snakerl.evaluation.runner.run_tests` (deterministic policies) with few tests, so the
figures take seconds, not the minutes of the 100-test evaluation. The obstacles, goal and accepting circle
of a test are read from a second env built exactly as ``run_tests`` builds its own (same seed, same batch
size), whose first reset draws the same tasks.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import re
from dataclasses import replace
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

from snakerl import make_env  # noqa: E402
from snakerl.arenas import field_name  # noqa: E402
from snakerl.config import Config, EnvConfig  # noqa: E402
from snakerl.env.arrays import to_numpy  # noqa: E402
from snakerl.training.checkpoint import load, write_text_atomic  # noqa: E402
from snakerl.training.loop import CHECKPOINT  # noqa: E402

FIG8 = "fig8_fictitious_play.png"
END_WINDOW = 100_000  # env steps over which Fig. 8's curves are read where they end
FIG10 = "fig10_navigation_paths.png"
FIG11 = "fig11_event_actions.png"
OBSTACLE_AWARE = "obstacle_aware_ppoc_cpg"  # runner.CONTROLLERS key
PATH_TESTS = 1  # test tasks drawn per snapshot in Fig. 10
PATH_COLUMNS = 4  # Fig. 10 panels per row (one test)
EVENT_TESTS = 4  # test tasks searched for event windows in Fig. 11
WINDOW_S = 6.0  # length of a Fig. 11 window
LEAD_S = 0.5  # time shown before a contact's onset
DPI = 110
PHASE_COLOURS = {"evaluation": "0.85", "R": "#f4c7a1", "C": "#a9c8ec"}
log = logging.getLogger(__name__)


# ---------------------------------------------------------------------------------------------- histories
def read_history(stage_dir: Path) -> list[dict]:
    """A stage's per-iteration history rows: ``curves.csv`` (numbers parsed) or the checkpoint's state."""
    csv_path = stage_dir / "curves.csv"
    if csv_path.exists():
        with open(csv_path, newline="") as f:
            return [{k: _number(v) for k, v in row.items()} for row in csv.DictReader(f)]
    ckpt = stage_dir / CHECKPOINT
    if ckpt.exists():
        return list(load(ckpt)["state"]["history"])
    return []


def _number(text: str):
    if text == "":
        return math.nan
    try:
        return float(text)
    except ValueError:
        return text


def phase_spans(history: list[dict]) -> list[tuple[str, float, float]]:
    """(phase, first env step, last env step) of each phase, in the order they ran."""
    spans: list[list] = []
    previous_end = 0.0
    for row in history:
        if spans and spans[-1][0] == row["phase"]:
            spans[-1][2] = row["frames"]
        else:
            if spans:
                previous_end = spans[-1][2]
            spans.append([row["phase"], previous_end, row["frames"]])
    return [tuple(s) for s in spans]


def _smooth(y: np.ndarray, window: int) -> np.ndarray:
    if window <= 1 or len(y) < window:
        return y
    kernel = np.ones(window) / window
    padded = np.concatenate((np.full(window - 1, y[0]), y))
    return np.convolve(padded, kernel, mode="valid")


def _curve(history: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    rows = [r for r in history if r.get("episode_reward") == r.get("episode_reward")]
    return (np.array([r["frames"] for r in rows], dtype=float),
            np.array([r["episode_reward"] for r in rows], dtype=float))


def curve_end(history: list[dict], end: float, window: float = END_WINDOW) -> dict:
    """Mean episode reward of the batches in the env-step window (end - window, end], with its standard error:
    where a learning curve ends, read the same way for fictitious play and the single player."""
    x, y = _curve(history)
    y = y[(x > end - window) & (x <= end)]
    sem = float(y.std(ddof=1) / np.sqrt(len(y))) if len(y) > 1 else math.nan
    return {"mean": float(y.mean()) if len(y) else math.nan, "sem": sem, "batches": int(len(y)),
            "window_env_steps": [float(end - window), float(end)]}


def plot_fictitious_play(run: Path, out: Path) -> Path | None:
    """Fig. 8: expected episode reward vs env steps of fictitious play, phases shaded and labelled, beside the
    single-player baseline when the run has it. Returns ``out``, or None without a fictitious-play history.

    Beside the figure, ``<out>.json`` gives where both curves end (``curve_end`` over the last ``END_WINDOW``
    env steps of the shorter run, so both are read at the same env steps) and their difference."""
    run = Path(run)
    history = read_history(run / "fictitious_play")
    if not history:
        return None
    single = read_history(run / "single_player")
    fig, ax = plt.subplots(figsize=(9, 4.5))
    x, y = _curve(history)
    window = max(1, len(x) // 40)
    spans = phase_spans(history)
    for name, start, end in spans:
        colour = PHASE_COLOURS.get(name, PHASE_COLOURS.get(name[:1], "0.9"))
        ax.axvspan(start, end, color=colour, alpha=0.5, lw=0)
        ax.axvline(end, color="0.5", lw=0.6, ls=":")
    ax.plot(x, y, color="C3", alpha=0.3 if window > 1 else 1.0, lw=0.8)
    ax.plot(x, _smooth(y, window), color="C3", lw=1.8, label="fictitious play (C1 + R2)")
    if single:
        xs, ys = _curve(single)
        ws = max(1, len(xs) // 40)
        ax.plot(xs, ys, color="C0", alpha=0.3 if ws > 1 else 1.0, lw=0.8)
        ax.plot(xs, _smooth(ys, ws), color="C0", lw=1.8, label="single player (C1 alone)")
    ax.set_xlim(0, max(x.max(), _curve(single)[0].max() if single else 0))
    end = min(x.max(), _curve(single)[0].max()) if single else x.max()
    ends = {"fictitious_play": curve_end(history, end)}
    if single:
        ends["single_player"] = curve_end(single, end)
        fp, sp = ends["fictitious_play"], ends["single_player"]
        ends["fictitious_play_minus_single_player"] = {"mean": fp["mean"] - sp["mean"],
                                                       "sem": math.hypot(fp["sem"], sp["sem"])}
        # the paper's single player never surpasses where its frozen evaluation phase ended: read that too
        _, start, stop = phase_spans(single)[0]
        ends["single_player_evaluation_phase"] = curve_end(single, stop, stop - start)
    top = ax.get_ylim()[1]
    for name, start, end in spans:
        ax.text((start + end) / 2, top, name, ha="center", va="bottom", fontsize=8)
    ax.set_xlabel("env steps")
    ax.set_ylabel("expected episode reward")
    ax.set_title("Learning process of the fictitious cooperative game (obstacle-field training scenario)", pad=16)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=DPI)
    plt.close(fig)
    write_text_atomic(json.dumps(ends, indent=2), out.with_suffix(".json"))
    return out


# ---------------------------------------------------------------------------------------------- rollouts
def snapshot_dirs(run: Path) -> list[Path]:
    """Fictitious-play snapshots in the order their phases ran: evaluation, then R1, C2, R3, ..."""

    def order(path: Path) -> tuple[int, str]:
        if path.name == "evaluation":
            return (0, "")
        match = re.fullmatch(r"[A-Za-z]+(\d+)", path.name)
        return (int(match.group(1)) if match else 10**6, path.name)

    root = Path(run) / "fictitious_play" / "snapshots"
    if not root.is_dir():
        return []
    return sorted((p for p in root.iterdir() if p.is_dir() and (p / "c1.pt").exists() and (p / "r2.pt").exists()),
                  key=order)


def _stack(trace: list[dict]) -> dict[str, np.ndarray]:
    """Per-step trace dicts -> arrays [traces, T, ...]."""
    return {k: np.stack([step[k] for step in trace], axis=1) for k in trace[0]}


def _rollout(cfg: Config, env_cfg: EnvConfig, run: Path, stage_dir: Path, tests: int) -> dict[str, np.ndarray]:
    from snakerl.evaluation.runner import controller_policy, run_tests

    policy = controller_policy(OBSTACLE_AWARE, cfg, env_cfg, run, stage_dir=stage_dir)
    rec = run_tests(env_cfg, policy, tests, cfg.budget.eval_max_steps, cfg.seed, traces=tests)
    return _stack(rec["trace"]) | {"dt": rec["dt"]}


def first_tasks(env_cfg: EnvConfig, tests: int, max_steps: int, seed: int) -> dict[str, np.ndarray]:
    """Start, goal, accepting radius and obstacle centres [tests, M, 2] of the first task of each test of
    ``run_tests(env_cfg, ..., tests, max_steps, seed)``: its env's first reset, repeated."""
    env = make_env(replace(env_cfg, episode_steps=max_steps + 1), num_envs=tests, seed=seed)
    env.reset()
    return {"start": to_numpy(env.position), "goal": to_numpy(env.task.goal),
            "radius": to_numpy(env.radii[env.task.level]), "obstacles": to_numpy(env.obstacles),
            "obstacle_radius": env_cfg.obstacles.radius}


def _phase_frames(run: Path) -> dict[str, float]:
    return {name: end for name, _, end in phase_spans(read_history(run / "fictitious_play"))}


def plot_navigation_paths(run: Path, cfg: Config, env_cfg: EnvConfig, out: Path,
                          tests: int = PATH_TESTS) -> Path | None:
    """Fig. 10: head paths of the obstacle-aware controller of every snapshot on the same seeded test task(s),
    coloured by the reward of each step; obstacles, goal and accepting circle. One subplot per snapshot."""
    run = Path(run)
    snapshots = snapshot_dirs(run)
    if not snapshots:
        return None
    tasks = first_tasks(env_cfg, tests, cfg.budget.eval_max_steps, cfg.seed)
    rollouts = [_rollout(cfg, env_cfg, run, s, tests) for s in snapshots]
    rewards = np.concatenate([r["reward"][..., 0][r["active"]] for r in rollouts])
    lo, hi = np.percentile(rewards, [2, 98]) if rewards.size else (0.0, 1.0)
    norm = plt.Normalize(lo, hi if hi > lo else lo + 1e-6)
    frames = _phase_frames(run)
    # one panel per (test, snapshot): a row per test, or (one test) rows of at most PATH_COLUMNS snapshots
    panels = [(j, k) for j in range(tests) for k in range(len(snapshots))]
    cols = len(snapshots) if tests > 1 else min(PATH_COLUMNS, len(snapshots))
    rows = math.ceil(len(panels) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols + 1.0, 3.9 * rows + 0.4), squeeze=False,
                             layout="constrained")
    line = None
    for i, (ax, (j, k)) in enumerate(zip(axes.flat, panels)):
        roll, snapshot = rollouts[k], snapshots[k]
        for centre in tasks["obstacles"][j]:
            ax.add_patch(Circle(centre, tasks["obstacle_radius"], color="0.45", lw=0))
        goal = tasks["goal"][j]
        ax.add_patch(Circle(goal, tasks["radius"][j], fill=False, ls="--", color="tab:green", lw=1.0))
        ax.plot(*goal, marker="*", color="tab:green", ms=10)
        active = roll["active"][j]
        path = np.concatenate((tasks["start"][j][None], roll["head_position"][j][active]))
        points = path[:, None, :]
        line = LineCollection(np.concatenate((points[:-1], points[1:]), axis=1), cmap="viridis", norm=norm, lw=2.0)
        line.set_array(roll["reward"][j, active, 0])
        ax.add_collection(line)
        ax.plot(*tasks["start"][j], marker="o", color="k", ms=4)
        steps = frames.get(snapshot.name)
        ax.set_title(snapshot.name + (f" ({int(steps)} env steps)" if steps is not None else "")
                     + (f", test {j}" if tests > 1 else ""), fontsize=9)
        ax.set_aspect("equal")
        ax.autoscale_view()
        ax.margins(0.08)
        ax.set_xlabel("x (m)")
        if i % cols == 0:
            ax.set_ylabel("y (m)")
    for ax in list(axes.flat)[len(panels):]:
        ax.set_visible(False)
    if line is not None:
        fig.colorbar(line, ax=list(axes.flat), label="reward per step", shrink=0.85)
    fig.suptitle("Navigation paths of obstacle-aware PPOC-CPG at successive fictitious-play phases", fontsize=10)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=DPI)
    plt.close(fig)
    return out


# ---------------------------------------------------------------------------------------------- events
def find_windows(roll: dict[str, np.ndarray], window: int, lead: int) -> dict[str, tuple[int, int, int] | None]:
    """Windows (test, first step, last step + 1) of ``window`` steps: around the onset of an f1 < 0 and of an
    f1 > 0 contact (the onset ``lead`` steps in, the window with the most such steps preferred) and one
    without any contact force or event (else without f1) throughout; None where the traces have none."""
    f = roll["contact_force"]
    f1 = f[..., 0]
    active = roll["active"]
    tests, steps = f1.shape
    found: dict[str, tuple[int, int, int] | None] = {}
    for name, cond in (("f1 < 0", f1 < 0), ("f1 > 0", f1 > 0)):
        best, best_count = None, 0
        for j in range(tests):
            last = int(active[j].sum())  # traces stop being active for good once the task ends
            onsets = [t for t in range(last) if cond[j, t] and (t == 0 or not cond[j, t - 1])]
            for t in onsets:
                a = max(0, min(t - lead, last - window))
                b = min(last, a + window)
                count = int(cond[j, a:b].sum())
                if count > best_count:
                    best, best_count = (j, a, b), count
        found[name] = best
    free = ~np.any(f != 0, axis=-1)
    if "event" in roll:
        free_strict = free & ~roll["event"][..., 0].astype(bool)
    else:
        free_strict = free
    found["no contact"] = None
    for cond in (free_strict, free, f1 == 0):
        for j in range(tests):
            last = int(active[j].sum())
            for a in range(0, max(0, last - window) + 1):
                if last >= window and cond[j, a:a + window].all():
                    found["no contact"] = (j, a, a + window)
                    break
            if found["no contact"]:
                break
        if found["no contact"]:
            break
    return found


def plot_event_actions(run: Path, cfg: Config, env_cfg: EnvConfig, out: Path, tests: int = EVENT_TESTS,
                       stage_dir: Path | None = None, r2_response: dict | None = None) -> Path | None:
    """Fig. 11: head-link tonic inputs of C1, R2 and the mixer, K_f^-0.5 and kappa_1 over ~6 s windows around
    f1 < 0, f1 > 0 and no contact, for the final obstacle-aware controller (``fictitious_play/``); with
    ``r2_response`` (an evaluation's, snakerl.evaluation.metrics.r2_response) a third row shows the
    distribution of u2 - 0.5 on all triggered steps of each case."""
    run = Path(run)
    stage_dir = stage_dir or run / "fictitious_play"
    if not ((stage_dir / "c1.pt").exists() and (stage_dir / "r2.pt").exists()):
        return None
    roll = _rollout(cfg, env_cfg, run, stage_dir, tests)
    dt = float(roll["dt"])
    window, lead = max(2, int(round(WINDOW_S / dt))), int(round(LEAD_S / dt))
    windows = find_windows(roll, window, lead)
    fig, axes = plt.subplots(3 if r2_response else 2, 3, figsize=(14, 8.5 if r2_response else 6), squeeze=False)
    for col, (name, where) in enumerate(windows.items()):
        top, bottom = axes[0, col], axes[1, col]
        bottom.sharex(top)
        top.set_title(f"({'abc'[col]}) {name}", fontsize=10)
        bottom.set_xlabel("t (s)")
        if where is None:
            top.text(0.5, 0.5, f"no window with {name}\nin {tests} test trace(s)", ha="center", va="center",
                     transform=top.transAxes)
            continue
        j, a, b = where
        t = (np.arange(a, b) - a + 1) * dt
        top.plot(t, roll["tonic_c1"][j, a:b, 0], label="$u_1$ (C1)")
        top.plot(t, roll["tonic_r2"][j, a:b, 0], label="$u_2$ (R2)")
        top.plot(t, roll["tonic_mixed"][j, a:b, 0], label="$u$ (mixed)", lw=2)
        top.plot(t, roll["kf"][j, a:b, 0] ** -0.5, label="$K_f^{-0.5}$", ls="--", color="k")
        if "event" in roll:
            ev = roll["event"][j, a:b, 0].astype(bool)
            top.fill_between(t, 0, 1, where=ev, transform=top.get_xaxis_transform(), color="0.85", step="mid",
                             label="event", zorder=0)
        bottom.plot(t, roll["curvature"][j, a:b, 0], color="C4", label=r"$\kappa_1$ (1/m)")
        bottom.set_ylabel(r"$\kappa_1$ (1/m)")
        force = bottom.twinx()
        force.step(t, roll["contact_force"][j, a:b, 0], where="mid", color="C3", label="$f_1$")
        force.set_ylabel("$f_1$", color="C3")
        top.text(0.99, 0.02, f"test {j}, steps {a + 1}-{b}", ha="right", va="bottom", fontsize=7,
                 transform=top.transAxes)
        if col == 0:
            top.legend(fontsize=7, loc="upper left")
    axes[0, 0].set_ylabel("head-link tonic input")
    if r2_response:
        _plot_r2_histograms(axes[2], r2_response)
    fig.suptitle("Head-link actions of obstacle-aware PPOC-CPG around contact events", fontsize=11)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=DPI)
    plt.close(fig)
    return out


def _plot_r2_histograms(axes, r2: dict) -> None:
    """One histogram of u2 - 0.5 on triggered steps per case (f1 < 0, f1 > 0, no f1 contact)."""
    hist = r2["u2_minus_half_histogram"]
    bins = np.asarray(hist["bins"])
    for ax, case, label in zip(axes, ("f1_neg", "f1_pos", "no_contact"), ("f1 < 0", "f1 > 0", "no f1 contact")):
        counts = np.asarray(hist[case], dtype=float)
        share = counts / counts.sum() if counts.sum() else counts
        ax.stairs(share, bins, fill=True, alpha=0.6)
        mean = r2["head_u2"][case]
        if mean is not None:
            ax.axvline(mean - 0.5, color="k", ls="--", lw=1)
        ax.set_title(f"u2 - 0.5 on triggered steps, {label} ({r2['steps'][case]} steps"
                     + (f", mean {mean - 0.5:+.3f})" if mean is not None else ")"), fontsize=9)
        ax.set_xlabel("$u_2 - 0.5$ (head link)")
    axes[0].set_ylabel("share of steps")


# ---------------------------------------------------------------------------------------------- all
def scenario_tag(env_cfg: EnvConfig) -> str:
    """A file-name tag of the scenario a figure shows, e.g. ``test_5x6_goal2m_0-90deg_r0.1``."""
    ob, goal = env_cfg.obstacles, env_cfg.goal
    field = field_name(ob)
    return (f"{env_cfg.scenario}_{field}_goal{goal.distance:g}m_{goal.angle_min_deg:g}-{goal.angle_max_deg:g}deg"
            f"_r{goal.accept_radii[goal.level]:g}")


def make_figures(run_dir: Path, cfg: Config, env_cfg: EnvConfig, out: Path | None = None,
                 r2_responses: dict | None = None) -> list[Path]:
    """Write Figs. 8, 10 and 11 (those the stages present allow) into ``run_dir``, or into each run of a sweep
    directory; ``env_cfg`` is the scenario the rollouts use (the test scenario). With ``out`` they go to
    ``out`` (a sweep's runs in sub-directories) instead, Figs. 10 and 11 named with the tag of the scenario
    they roll, and nothing under ``run_dir`` is written. ``r2_responses`` maps a run (its path relative to
    ``run_dir``, "." for ``run_dir`` itself) to its evaluation's R2 response, drawn in Fig. 11.
    Returns the files written."""
    from snakerl.evaluation.runner import run_dirs

    run_dir = Path(run_dir)
    written = []
    for run in run_dirs(run_dir):
        where = run if out is None else Path(out) / run.relative_to(run_dir)
        tag = "" if out is None else f"_{scenario_tag(env_cfg)}"
        r2 = (r2_responses or {}).get(str(run.relative_to(run_dir)))
        for result in (plot_fictitious_play(run, where / FIG8),
                       plot_navigation_paths(run, cfg, env_cfg, where / f"{Path(FIG10).stem}{tag}.png"),
                       plot_event_actions(run, cfg, env_cfg, where / f"{Path(FIG11).stem}{tag}.png", r2_response=r2)):
            if result is not None:
                log.info("wrote %s", result)
                written.append(result)
    return written
