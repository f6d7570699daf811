defaults:
  - budget_schema
  - _self_

num_envs: 32
frames_per_batch: 4096
pretrain_frames: 2000000
vanilla_frames: 2000000
checkpoint_every: 10
eval_tests: 100
