# The test scenario with a sensor from outside the package (tests/plugins/tail_velocity.py): the env emits it as
# the observation `tail_velocity`, which no trained policy reads.
defaults:
  - test
  - _self_

sensors:
  tail_velocity: tail_velocity.sensor
