# @package _global_
# Tiny budget for tests: every stage, and the whole pipeline, in well under 2 minutes on 2 cores.
budget:
  name: smoke
  num_envs: 4
  frames_per_batch: 256
  pretrain_frames: 512
  train_frames: 512
  vanilla_frames: 512
  checkpoint_every: 1
  eval_tests: 2
  eval_max_steps: 100
algo:
  ppo:
    minibatch_size: 128
    epochs: 1
  fp:
    max_rounds: 2
    eval_frames: 256
    phase_budget_frames: [512, 512]
