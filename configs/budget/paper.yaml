# @package _global_
# The budget that makes the committed results (see README for the wall time on 2 cores).
budget:
  name: paper
  num_envs: 32
  frames_per_batch: 4096
  pretrain_frames: 1500000
  train_frames: 1500000  # stage=train (controller=NAME alone)
  vanilla_frames: 1500000
  checkpoint_every: 10
  eval_tests: 100
  eval_max_steps: 1200
