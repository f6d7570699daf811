"""Record a rollout of one snake to a Rerun .rrd file: a trained controller on evaluation tasks, or (without
``run_dir``) the open-loop CPG gait (u_e = 0.5, K_f mid-range).

    python experiments/record.py run_dir=results/paper                         # obstacle-aware PPOC-CPG, test scenario
    python experiments/record.py run_dir=results/paper controller=ppoc_cpg     # the obstacle-free PPOC-CPG
    python experiments/record.py run_dir=results/paper controller=vanilla_ppo tests=100 seed=0 steps=1200
    python experiments/record.py env=free out=gait.rrd steps=600               # the open-loop gait

With ``run_dir`` (one run, not a sweep) the ``controller`` group picks the trained controller, as Table I
names them: ``contact_aware`` -> obstacle_aware_ppoc_cpg (``fictitious_play/``), ``ppoc_cpg`` ->
obstacle_free_ppoc_cpg (``pretrain/``), ``vanilla_ppo`` -> vanilla_ppo (``vanilla/``); any other registered
controller -> its ``stage=train`` directory (``train_<name>/``), logging what its spec's ``record_keys`` name. It acts
deterministically, as in evaluation, in the test scenario (or the scenario an explicit ``env=`` names). The
env is built as ``experiments/evaluate.py`` builds its own: ``tests`` snakes (default 1) from ``seed``, of
which snake 0 is recorded, so with the same ``tests`` and ``seed`` the first recorded task is evaluation
test 0; tasks that end give way to new ones and the recording goes on. Besides everything the world recording
has (snakerl.viz.rerun_log), it logs the controller's outputs per step:

- ``c1/option`` and ``c1/termination``: C1's option o and termination probability beta;
- ``c1/tonic/<link>``: C1's tonic input u1 (0-based link index);
- ``r2/trigger``: the event flag R2 acted on (the step's observation); ``r2/tonic/<link>``: R2's tonic
  input u2 (contact_aware only);
- ``mixer/tonic/<link>``: the mixed tonic input u sent to the CPG.

``out`` defaults to ``<run_dir>/<controller>.rrd`` (trained) or ``<run_dir>/gait.rrd`` (gait); ``steps``
(control steps) to ``budget.eval_max_steps`` (trained) or 600 (gait). Replay with ``rerun FILE.rrd``.
"""

import logging
from dataclasses import replace
from pathlib import Path

import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

import snakerl
from snakerl.cli import entry, env_chosen, output_file, run_dir, scenario_envs
from snakerl.config import ConfigError
from snakerl.controllers import spec_of
from snakerl.evaluation.runner import PAPER_ROWS, ROWS, case_env, controller_policy, run_dirs
from snakerl.viz import TrajectoryRecorder, open_loop_gait, record_rollout

DEFAULT_STEPS = 600
log = logging.getLogger(__name__)
TRAINED_NAME = {ROWS[name].kind: name for name in PAPER_ROWS}  # controller.name -> Table I name


def record_trained(cfg, steps: int) -> Path:
    run = Path(cfg.run_dir)
    if not run.is_dir():
        raise ConfigError(f"run_dir={cfg.run_dir!r} is invalid: allowed an existing run directory")
    runs = run_dirs(run)
    if runs != [run]:
        raise ConfigError(f"run_dir={cfg.run_dir!r} is invalid: allowed one run, not a sweep (e.g. {runs[0]})")
    spec = spec_of(cfg.controller)
    name = TRAINED_NAME.get(cfg.controller.name, cfg.controller.name)  # any other: its stage=train row
    env_cfg = case_env(name, cfg.env if env_chosen() else scenario_envs(cfg)["test"])
    tests = cfg.tests or 1
    out = output_file("out", cfg.out) if cfg.out else run / f"{name}.rrd"
    policy = controller_policy(name, cfg, env_cfg, run)
    log.info("recording %s of %s for %d steps into %s", name, run, steps, out)
    env = snakerl.make_env(replace(env_cfg, episode_steps=steps + 1), num_envs=tests, seed=cfg.seed, policy=policy)
    extra = dict(spec.record_keys or {})
    views = sorted({path.split("/")[0] for path in extra})
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC), \
            TrajectoryRecorder(out, env, extra_views=views) as recorder:
        record_rollout(env, policy, recorder, steps, extra_keys=extra)
    return out


@entry
def main(cfg, raw) -> None:
    trained = bool(cfg.run_dir)
    steps = (cfg.budget.eval_max_steps if trained else DEFAULT_STEPS) if cfg.steps is None else cfg.steps
    if trained:
        out = record_trained(cfg, steps)
    else:
        out = output_file("out", cfg.out) if cfg.out else run_dir(cfg) / "gait.rrd"
        log.info("recording the open-loop gait (%s scenario) for %d steps into %s", cfg.env.scenario, steps, out)
        env = snakerl.make_env(cfg.env, num_envs=1, seed=cfg.seed)
        with TrajectoryRecorder(out, env) as recorder:
            record_rollout(env, open_loop_gait(env), recorder, steps)
    log.info("wrote %s (replay: rerun %s)", out, out)
    print(out)


if __name__ == "__main__":
    main()
