# The train scenario with per-snake domain randomisation (env.randomize's ranges, configs/env/base.yaml), for
# training the pipeline in randomised worlds (docs/robustness.md): scenarios.train=train_randomized.
defaults:
  - train
  - _self_

scenario: train_randomized
randomize:
  enabled: true
