# Tiny budget for tests: every stage in well under 2 minutes on 2 cores.
defaults:
  - budget_schema
  - _self_

num_envs: 4
frames_per_batch: 256
pretrain_frames: 512
vanilla_frames: 512
checkpoint_every: 1
eval_tests: 2
