# Vanilla PPO: an MLP from the state straight to chamber commands (env actuation: direct), no CPG.
defaults:
  - contact_aware
  - _self_

name: vanilla_ppo
