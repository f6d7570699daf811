# Obstacle-free scenario: pretraining of C1 (PPOC-CPG) and the vanilla PPO baseline.
defaults:
  - base
  - _self_

scenario: free
obstacles:
  enabled: false
