"""Evaluation of trained controllers on a fixed, seeded set of test tasks: Table I and its ablations.

Every test is one task from a fresh reset: the snake at the origin, one goal and one obstacle field drawn
from the env's seeded RNG. All tests run side by side in one batch (num_envs = tests), and every controller
meets the same tasks, because a reset with the same seed draws the same goals, fields, CPG starts and
pressure noise. Policies act deterministically.

A task ends at its first success, starvation or miss; one still running after ``budget.eval_max_steps``
control steps is a timeout, counted apart from the paper's two failure modes. The env runs with
``failures_end_tasks`` off and the runner applies the task rules itself (the env's own ``update_rules``), so
that a test's end is the first of its success and its failure, and the env keeps stepping it only while it
runs. A timeout is also marked *stalled* when the head's net displacement over its last
``STALL_WINDOW_S`` stayed below the jam speed v0.

Besides the paper's three rows (``PAPER_ROWS``), every evaluation runs the ablations that say what R2 adds
on the same tasks: the single-player C1, the fictitious-play pair with R2 held at u2 = 0.5 and the
fictitious-play C1 without mixing; ``PAIRED`` lists the paired differences reported with bootstrap intervals.
Every registered controller trained by ``stage=train`` (its directory ``train_<name>``) gets a row of its own.
"""

from __future__ import annotations

import json
import logging
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from snakerl import make_env
from snakerl.config import Config, ConfigError, EnvConfig, EventConfig, MixingConfig
from snakerl.env.task import FAILURE_NONE, TaskState, gait_window_steps, update_rules
from snakerl.evaluation.metrics import (METRICS, nan_mean, nan_std, paired_difference, pool_tests, r2_response,
                                        scenario_text, summarise, write_table)
from snakerl.machine import fingerprint
from snakerl.controllers import CONTROLLERS as REGISTERED
from snakerl.controllers import as_controller, build_controller, hold_r2_neutral, load_networks, spec_of
from snakerl.training.checkpoint import write_text_atomic
from snakerl.training.rundir import OWN_SETTINGS, RETIRED, recorded_settings, schema_defaults, schema_key

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Case:
    """One evaluated controller: how its policy is built and where its networks come from."""

    kind: str  # the registered controller the networks are built as
    stage: str  # stage directory holding the networks
    networks: tuple[str, ...] | None = None  # None: all of the controller's networks
    r2_neutral: bool = False  # R2's tonic output held at u2 = 0.5 (the mixer unchanged)

    def trained(self, run: Path) -> bool:
        """Whether ``run`` holds this row's networks."""
        spec = REGISTERED[self.kind]
        files = {spec.file_of(self.kind, n) for n in self.networks} if self.networks else (
            set(spec.files.values()) if spec.files else {f"{self.kind}.pt"})
        return all((run / self.stage / f).exists() for f in files)


ROWS = {  # the paper's rows and the ablations that say what R2 adds
    "obstacle_aware_ppoc_cpg": Case("contact_aware", "fictitious_play", ("c1", "r2_actor", "r2_critic")),
    "obstacle_free_ppoc_cpg": Case("ppoc_cpg", "pretrain", ("c1",)),
    "vanilla_ppo": Case("vanilla_ppo", "vanilla", ("vanilla_actor", "vanilla_critic")),
    "single_player_ppoc_cpg": Case("ppoc_cpg", "single_player", ("c1",)),
    "obstacle_aware_r2_neutral": Case("contact_aware", "fictitious_play", ("c1",), r2_neutral=True),
    "obstacle_aware_c1_only": Case("ppoc_cpg", "fictitious_play", ("c1",)),
    "single_player_damped": Case("contact_aware", "single_player_damped", ("c1",), r2_neutral=True),
}
PAPER_ROWS = ("obstacle_aware_ppoc_cpg", "obstacle_free_ppoc_cpg", "vanilla_ppo")
PAIRED = {
    "aware_minus_single_player": ("obstacle_aware_ppoc_cpg", "single_player_ppoc_cpg"),
    "aware_minus_r2_neutral": ("obstacle_aware_ppoc_cpg", "obstacle_aware_r2_neutral"),
    "aware_minus_c1_only": ("obstacle_aware_ppoc_cpg", "obstacle_aware_c1_only"),
    "aware_minus_free": ("obstacle_aware_ppoc_cpg", "obstacle_free_ppoc_cpg"),
    "aware_minus_vanilla": ("obstacle_aware_ppoc_cpg", "vanilla_ppo"),
    "aware_minus_single_player_damped": ("obstacle_aware_ppoc_cpg", "single_player_damped"),
}


def row(name: str) -> Case:
    """Row ``name``: one of ``ROWS``, or a registered controller trained alone (``train_<name>/``), named after
    the controller (``train_<name>`` where that name is one of ``ROWS``, as ``vanilla_ppo`` is)."""
    if name in ROWS:
        return ROWS[name]
    kind = name[len("train_"):] if name.startswith("train_") and name[len("train_"):] in ROWS else name
    if kind in REGISTERED:
        return Case(kind, f"train_{kind}")
    raise ConfigError(f"row={name!r} is invalid: allowed {'|'.join([*ROWS, *REGISTERED])}")


def cases(cfg: Config) -> dict[str, Case]:
    """The paper's rows, then one row per registered controller trained alone by ``stage=train``."""
    spec_of(cfg.controller)  # registers a plugin controller the command line names
    return {name: row(name) for name in [*ROWS, *(f"train_{n}" if n in ROWS else n for n in REGISTERED)]}


FAILURE_TIMEOUT = 3
STALL_WINDOW_S = 30.0
TRACE_KEYS = ("head_position", "reward", "contact_force", "nearest_obstacle", "tonic_c1", "tonic_r2", "tonic_mixed", "kf",
              "curvature", "event", "option", "beta")


class TaskTracker:
    """The task rules applied to a batch of tests as their signals arrive: which still run, how each ended."""

    def __init__(self, env_cfg: EnvConfig, tests: int):
        self.cfg = env_cfg
        self.task = TaskState.zeros(tests, 0, gait_window_steps(env_cfg))
        self.active = np.ones(tests, dtype=bool)
        self.success = np.zeros(tests, dtype=bool)
        self.failure = np.zeros(tests, dtype=np.int64)
        self.steps = np.zeros(tests, dtype=np.int64)
        self.jam_steps = np.zeros(tests, dtype=np.int64)
        self.head_path = np.zeros(tests)
        self.com_path = np.zeros(tests)
        self.reward = np.zeros(tests)

    def step(self, head_contact, goal_speed, reached, head_step, com_step, reward) -> None:
        jammed, failed = update_rules(self.cfg, self.task, head_contact, goal_speed, reached)
        a = self.active
        self.steps[a] += 1
        self.jam_steps[a] += jammed[a]
        self.head_path[a] += head_step[a]
        self.com_path[a] += com_step[a]
        self.reward[a] += reward[a]
        self.success |= a & reached
        self.failure = np.where(a & (failed != FAILURE_NONE), failed, self.failure)
        self.active = a & ~reached & (failed == FAILURE_NONE)

    def record(self, positions: np.ndarray, dt: float, v0: float) -> dict:
        failure = np.where(self.active, FAILURE_TIMEOUT, self.failure)
        timed_out = failure == FAILURE_TIMEOUT
        return {"success": self.success.copy(), "failure": failure,
                "stalled": stalled(positions, self.steps, timed_out, int(round(STALL_WINDOW_S / dt)),
                                   v0 * STALL_WINDOW_S),
                "duration_s": self.steps * dt, "jam_time_s": self.jam_steps * dt, "head_path_m": self.head_path.copy(),
                "com_path_m": self.com_path.copy(), "reward": self.reward.copy()}


def run_tests(env_cfg: EnvConfig, policy, tests: int, max_steps: int, seed: int, traces: int = 0) -> dict:
    """Roll ``tests`` tasks. Returns per-test arrays, the head-link R2 samples on triggered steps (``r2``), and
    for the first ``traces`` tests per-step traces (with ``active``: the test still running)."""
    env = make_env(replace(env_cfg, episode_steps=max_steps + 1, failures_end_tasks=False), num_envs=tests,
                   seed=seed, policy=policy)
    dt = env_cfg.control_dt
    tracker = TaskTracker(env_cfg, tests)
    r2_samples: list[np.ndarray] = []  # [steps, 3] rows (f1, u2, u) of triggered, still-running steps
    trace: list[dict] = []
    td = env.reset()
    positions = [td.get("head_position").numpy().astype(np.float64)]
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(max_steps):
            td = env.step(policy(td))
            nxt = td.get("next")
            if "tonic_r2" in td.keys():
                on = tracker.active & td.get("event").squeeze(-1).numpy()
                r2_samples.append(np.stack((td.get("contact_force")[:, 0].numpy()[on],
                                            td.get("tonic_r2")[:, 0].numpy()[on],
                                            td.get("tonic_mixed")[:, 0].numpy()[on]), axis=1))
            if traces:
                trace.append({k: _value(td, k)[:traces].copy() for k in TRACE_KEYS if _value(td, k) is not None}
                             | {"active": tracker.active[:traces].copy()})
            head = nxt.get("head_position").numpy().astype(np.float64)
            speed = np.linalg.norm(nxt.get("velocity").numpy().astype(np.float64), axis=-1)
            tracker.step(nxt.get("head_contact").squeeze(-1).numpy(),
                         nxt.get("goal_velocity").squeeze(-1).numpy().astype(np.float64),
                         nxt.get("goal_reached").squeeze(-1).numpy(), np.linalg.norm(head - positions[-1], axis=-1),
                         speed * dt, nxt.get("reward").squeeze(-1).numpy().astype(np.float64))
            positions.append(head)
            if not tracker.active.any():
                break
            env.hold(~tracker.active)  # a test that has ended needs no more physics
            td = env.step_mdp(td)  # the env's precomputed step_mdp, the one collectors use
    r2 = np.concatenate(r2_samples) if r2_samples else None
    return tracker.record(np.stack(positions), dt, env_cfg.jam.v0) | {"r2": r2, "trace": trace, "dt": dt}


def stalled(positions: np.ndarray, steps: np.ndarray, timed_out: np.ndarray, window: int,
            min_displacement: float) -> np.ndarray:
    """Timed-out tests whose head moved less than ``min_displacement`` net over their last ``window`` steps;
    ``positions`` [T + 1, tests, 2] holds each test's head position after every step (row 0: the reset)."""
    rows = np.arange(positions.shape[1])
    start = positions[np.maximum(steps - window, 0), rows]
    return timed_out & (np.linalg.norm(positions[steps, rows] - start, axis=-1) < min_displacement)


def _value(td, key):
    """A key from the step's input (policy outputs) or its ``next`` (env outputs), as numpy."""
    for source in (td.get("next"), td):
        if key in source.keys():
            return source.get(key).float().numpy()
    return None


def case_env(name: str, env_cfg: EnvConfig) -> EnvConfig:
    """The env row ``name``'s controller runs in: its spec's actuation (vanilla PPO drives the chambers)."""
    return replace(env_cfg, actuation=REGISTERED[row(name).kind].actuation)


def controller_policy(name: str, cfg: Config, env_cfg: EnvConfig, stage_root: Path, stage_dir: Path | None = None):
    """The policy of row ``name`` with its networks from ``stage_root/<its stage>`` (or ``stage_dir``)."""
    case = row(name)
    check_trained_settings(cfg, env_cfg, stage_root)
    controller_cfg = cfg.controller if case.kind == cfg.controller.name else as_controller(cfg.controller, case.kind)
    controller = build_controller(controller_cfg, env_cfg)
    load_networks(controller, stage_dir or stage_root / case.stage, list(case.networks) if case.networks else None)
    return hold_r2_neutral(controller) if case.r2_neutral else controller.policy


def check_trained_settings(cfg: Config, env_cfg: EnvConfig, run: Path) -> None:
    """The mixer and R2's event trigger have no weights, so a run's networks load under whatever mixer and
    detection distance the command line gives: refuse any that differ from the run's record (older records,
    without a key, had its default). The trigger is read from the training scenario, where R2 learned."""
    recorded = recorded_settings(run)
    if recorded is None:
        return
    for key, value in recorded.items():
        kept = RETIRED.get(schema_key(key), value)
        if value != kept:
            raise ConfigError(f"run_dir={str(run)!r} is invalid: it was trained with {key}={value!r}, a setting "
                              f"retired from the core; allowed runs trained with {kept!r} (its code is at 26971f1: "
                              "docs/research_log.md, Retired from the core)")
    checks = {f"controller.mixing.{key}": (f"controller.mixing.{key}", default, getattr(cfg.controller.mixing, key))
              for key, default in asdict(MixingConfig()).items()}  # field: (recorded key, default, asked)
    checks["env.event.detection_distance"] = ("env.train.event.detection_distance", EventConfig().detection_distance,
                                              env_cfg.event.detection_distance)
    for field, (key, default, asked) in checks.items():
        trained = recorded.get(key, default)
        if trained != asked:
            raise ConfigError(f"{field}={asked} is invalid for run_dir={str(run)!r}: allowed {trained}, the "
                              "setting it was trained with (its run.json)")


def evaluate_one(cfg: Config, env_cfg: EnvConfig, run: Path, tests: int, seed: int,
                 rows: dict[str, Case]) -> dict:
    """Every row of ``rows`` whose networks ``run`` has, on the same ``tests`` tasks: {name: raw per-test record}."""
    records = {}
    trained = [name for name, case in rows.items() if case.trained(run)]
    for i, name in enumerate(trained, 1):
        log.info("evaluating %s, row %d of %d: %d tests of up to %d steps (%s)", name, i, len(trained), tests,
                 cfg.budget.eval_max_steps, run)
        env = case_env(name, env_cfg)
        records[name] = run_tests(env, controller_policy(name, cfg, env, run), tests, cfg.budget.eval_max_steps, seed)
    return records


def smoke_trained(run: Path) -> bool:
    """Whether ``run``'s run.json says it trained on ``budget=smoke``: its controllers are untrained."""
    return (recorded_settings(run) or {}).get("budget.name") == "smoke"


def holds_stages(path: Path) -> bool:
    """Whether ``path`` holds a stage directory of a row (the paper's or a ``train_<name>`` one)."""
    return any((path / case.stage).is_dir() for case in ROWS.values()) or any(path.glob("train_*/"))


def run_dirs(run_dir: Path) -> list[Path]:
    """The runs under ``run_dir``: itself if it holds stages, else each sub-directory that does (a sweep)."""
    if holds_stages(run_dir):
        return [run_dir]
    runs = sorted(p for p in run_dir.iterdir() if p.is_dir() and holds_stages(p))
    if not runs:
        raise ConfigError(f"run_dir={str(run_dir)!r} is invalid: allowed a run or sweep directory with trained stages")
    return runs


def evaluate_run(cfg: Config, env_cfg: EnvConfig, run_dir: Path, names: tuple[str, ...] | None = None) -> dict:
    """Evaluate the rows ``names`` (default: every row, :func:`cases`) of every run under ``run_dir``; write
    metrics.json and table.md.

    metrics.json: ``controllers`` (one row per controller: the default readings with 95% intervals, the
    failures and the other readings; for a sweep the mean over runs and each run), ``paired`` (``PAIRED``
    differences on the same tasks, runs pooled, with paired bootstrap intervals), ``r2_response`` (all runs
    pooled) and ``r2_response_by_run``; with ``versus`` (another run or sweep), ``versus`` (its paper rows on the
    same tasks) and, in ``paired``, each paper row minus its row there (:func:`compare_versus`)."""
    tests = cfg.tests or cfg.budget.eval_tests
    rows = cases(cfg)
    rows = rows if names is None else {name: rows[name] for name in names}
    runs = run_dirs(run_dir)
    for run in runs:  # before any test runs, so that a sweep with one mismatched run costs nothing
        check_trained_settings(cfg, env_cfg, run)
    labels = [str(r.relative_to(run_dir)) if r != run_dir else "." for r in runs]
    versus_dirs = versus_runs(cfg, env_cfg, labels) if cfg.versus else None
    per_run = {label: evaluate_one(cfg, env_cfg, r, tests, cfg.seed, rows) for label, r in zip(labels, runs)}
    controllers = summarise_runs(per_run, cfg.seed, list(rows))
    paired = {}
    for label, (a, b) in PAIRED.items():
        pairs = [(recs[a], recs[b]) for recs in per_run.values() if a in recs and b in recs]
        if pairs:
            paired[label] = pooled_difference(pairs, cfg.seed)
    versus = None
    if versus_dirs:
        versus, versus_paired = compare_versus(cfg, env_cfg, versus_dirs, per_run, tests, rows)
        paired |= versus_paired
    aware = {run: recs["obstacle_aware_ppoc_cpg"]["r2"] for run, recs in per_run.items()
             if "obstacle_aware_ppoc_cpg" in recs}
    metrics = {"controllers": controllers, "paired": paired,
               "r2_response": r2_response(np.concatenate(list(aware.values()))) if aware else None,
               "r2_response_by_run": {run: r2_response(samples) for run, samples in aware.items()},
               "default_readings": {"velocity": "head_path",
                                    "time_per_goal": "successes"},
               "tests": tests, "seed": cfg.seed, "runs": list(per_run), "scenario": scenario_text(env_cfg),
               "machine": fingerprint()}
    if versus:
        metrics["versus"] = versus
    smoke = [label for label, run in zip(per_run, runs) if smoke_trained(run)]
    if smoke:
        metrics["smoke_budget_runs"] = smoke
    out = Path(cfg.out) if cfg.out else run_dir
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(json.dumps(metrics, indent=2), out / "metrics.json")
    write_table(metrics, out / "table.md", paper=env_cfg.scenario == "test")
    print((out / "table.md").read_text())
    log.info("wrote %s and %s", out / "metrics.json", out / "table.md")
    return metrics


def versus_runs(cfg: Config, env_cfg: EnvConfig, labels: list[str]) -> dict[str, Path]:
    """The runs of ``cfg.versus`` matching the evaluated ones by name (``seedS`` against ``seedS``; ``.`` for a
    single run), checked before any test runs."""
    root = Path(cfg.versus)
    runs = {label: root if label == "." else root / label for label in labels}
    for label, run in runs.items():
        if not run.is_dir() or not holds_stages(run):
            raise ConfigError(f"versus={cfg.versus!r} is invalid: allowed a run or sweep directory holding the "
                              f"evaluated runs ({label!r} has no trained stages there)")
        check_trained_settings(cfg, env_cfg, run)
    return runs


def compare_versus(cfg: Config, env_cfg: EnvConfig, runs: dict[str, Path], per_run: dict[str, dict], tests: int,
                   rows: dict[str, Case]) -> tuple[dict, dict]:
    """The ``versus`` runs' paper rows that the evaluated runs have, on the same tasks: (metrics.json's ``versus``
    block with their rows, the ``<row>_minus_versus`` paired differences: the evaluated row minus that one, runs
    pooled, with a paired bootstrap interval): two recipes compared task by task."""
    theirs = {label: evaluate_one(cfg, env_cfg, run, tests, cfg.seed,
                                  {name: rows[name] for name in PAPER_ROWS if name in per_run[label]})
              for label, run in runs.items()}
    paired = {}
    for name in PAPER_ROWS:
        pairs = [(per_run[label][name], recs[name]) for label, recs in theirs.items() if name in recs]
        if pairs:
            paired[f"{name}_minus_versus"] = pooled_difference(pairs, cfg.seed)
    block = {"run_dir": cfg.versus, "runs": list(theirs), "controllers": summarise_runs(theirs, cfg.seed)}
    return block, paired


def summarise_runs(per_run: dict[str, dict], seed: int, names: list[str] | None = None) -> dict:
    """Each controller's row from the runs' raw records: a single run's own, else the mean over runs."""
    summaries = {run: {name: summarise(rec, seed=seed) for name, rec in records.items()}
                 for run, records in per_run.items()}
    return summaries["."] if list(summaries) == ["."] else mean_over_runs(summaries, names)


def pooled_difference(pairs: list[tuple[dict, dict]], seed: int) -> dict:
    """The paired difference of (a, b) records on the same tasks, each run's pair pooled end to end."""
    return paired_difference(pool_tests([a for a, _ in pairs]), pool_tests([b for _, b in pairs]), seed=seed)


def mean_over_runs(rows: dict[str, dict], names: list[str] | None = None) -> dict:
    """Each controller's row (of ``names``, default: every one in the order met) averaged over the runs that
    have it, with the spread and each run's row."""
    out = {}
    for name in names or list(dict.fromkeys(n for res in rows.values() for n in res)):
        per = {run: res[name] for run, res in rows.items() if name in res}
        if not per:
            continue
        first = next(iter(per.values()))
        mean = {k: nan_mean([r[k] for r in per.values()]) for k in METRICS}
        spread = {k: nan_std([r[k] for r in per.values()]) for k in METRICS}
        failures = {k: sum(r["failures"][k] for r in per.values()) for k in first["failures"]}
        out[name] = mean | {"tests": sum(r["tests"] for r in per.values()), "failures": failures,
                            "std_across_seeds": spread,
                            "ci95": {k: [nan_mean([r["ci95"][k][i] for r in per.values()]) for i in (0, 1)]
                                     for k in METRICS},
                            "readings": _mean_readings([r["readings"] for r in per.values()]),
                            "seeds": per}
    return out


def _mean_readings(readings: list[dict]) -> dict:
    """The ``readings`` blocks of several runs, averaged."""
    first = readings[0]
    if isinstance(first, dict):
        return {k: _mean_readings([r[k] for r in readings]) for k in first}
    return nan_mean(readings)


def stage_policy(stage_dir: Path, env_cfg: EnvConfig | None = None):
    """The deterministic policy of a trained stage directory, built with the settings its run recorded
    (run.json; defaults where it has none) for the run's test scenario, or ``env_cfg``: what
    :func:`snakerl.load_controller` returns. A plugin controller must be registered first (a config naming it,
    e.g. ``snakerl.compose(["controller=NAME"])`` with its YAML on Hydra's search path): nothing recorded in a
    run directory is imported."""
    return stage_setup(stage_dir, env_cfg)[0]


def stage_setup(stage_dir: Path, env_cfg: EnvConfig | None = None):
    """:func:`stage_policy` with the env config it acts in and its row's name: (policy, env config, row)."""
    from snakerl import compose
    from snakerl.controllers import Deterministic

    stage_dir = Path(stage_dir)
    name = next((n for n, c in ROWS.items() if c.stage == stage_dir.name), None)
    if name is None and stage_dir.name.startswith("train_"):
        name = stage_dir.name[len("train_"):]
    if name is None or not stage_dir.is_dir():
        raise ConfigError(f"stage_dir={str(stage_dir)!r} is invalid: allowed a trained stage directory "
                          f"({'|'.join(sorted({c.stage for c in ROWS.values()}))}|train_<controller>)")
    recorded = recorded_settings(stage_dir.parent) or {}
    own = recorded_settings(stage_dir, OWN_SETTINGS)  # a controller trained alone beside the run's others
    if own is not None:
        recorded = {k: v for k, v in recorded.items() if not k.startswith("controller.")} | own
    known = schema_defaults()
    overrides = [f"{key}={_override_value(value)}" for key, value in recorded.items()
                 if key.startswith("controller.") and key in known and not key.startswith("controller._target_")]
    overrides += [f"++{key}={_override_value(value)}" for key, value in recorded.items()
                  if key.startswith("controller.params.")]  # a plugin's own settings
    cfg = compose(overrides + [f"env.{key[len('env.test.'):]}={_override_value(value)}" for key, value in
                               recorded.items() if key.startswith("env.test.") and f"env.{key[9:]}" in known
                               and key != "env.test.scenario"] + ["env=test"])
    env_cfg = env_cfg or cfg.env
    if name not in ROWS and name not in REGISTERED:
        raise ConfigError(f"stage_dir={str(stage_dir)!r} is invalid: its controller {name!r} is not registered; "
                          "allowed a registered controller (import its module and register its spec in "
                          "snakerl.controllers.CONTROLLERS first: nothing a run directory records is imported)")
    case = row(name)
    env_cfg = case_env(name, env_cfg)
    controller_cfg = as_controller(cfg.controller, case.kind)
    controller = build_controller(controller_cfg, env_cfg)
    load_networks(controller, stage_dir, list(case.networks) if case.networks else None)
    return Deterministic(hold_r2_neutral(controller) if case.r2_neutral else controller.policy), env_cfg, name


def _override_value(value) -> str:
    """A recorded setting as the value of a Hydra override."""
    return json.dumps(value) if value is None or isinstance(value, (list, bool)) else str(value)
