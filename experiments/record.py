"""Record a rollout of one snake to a Rerun .rrd file: the open-loop CPG gait (u_e = 0.5, K_f mid-range).

    python experiments/record.py env=free out=gait.rrd steps=600

``out`` defaults to ``<run_dir>/gait.rrd``, ``steps`` (control steps) to 600. Replay with ``rerun FILE.rrd``.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import snakerl  # noqa: E402
from snakerl.cli import entry, run_dir  # noqa: E402
from snakerl.config import ConfigError  # noqa: E402
from snakerl.viz import TrajectoryRecorder, open_loop_gait, record_rollout  # noqa: E402

DEFAULT_STEPS = 600


@entry
def main(cfg, raw) -> None:
    steps = DEFAULT_STEPS if cfg.steps is None else cfg.steps
    if steps < 1:
        raise ConfigError(f"steps={steps!r} is invalid: allowed an integer >= 1")
    out = Path(cfg.out) if cfg.out else run_dir(cfg) / "gait.rrd"
    env = snakerl.make_env(cfg.env, num_envs=1, seed=cfg.seed)
    with TrajectoryRecorder(out, env) as recorder:
        record_rollout(env, open_loop_gait(env), recorder, steps)
    print(out)


if __name__ == "__main__":
    main()
