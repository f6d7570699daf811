# The free scenario with per-snake domain randomisation (env.randomize's ranges, configs/env/base.yaml), for
# training the pipeline in randomised worlds (docs/robustness.md): scenarios.free=free_randomized.
defaults:
  - free
  - _self_

scenario: free_randomized
randomize:
  enabled: true
