# The worlds of experiments/robustness.py (docs/robustness.md): every lag with every friction.
defaults:
  - grid_schema
  - _self_

lag: [0.04, 0.08, 0.15, 0.25]   # s, env.robot.pneumatics.lag (0.08: configs/env/base.yaml, Table I's world)
friction: [0.3, 0.6, 1.0]       # snake-post friction, read as env.robot.shell_friction (0.3: Table I's world)
