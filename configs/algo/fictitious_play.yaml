# PPO/PPOC hyperparameters and Algorithm 1 (fictitious play).
defaults:
  - algo_schema
  - _self_

ppo:
  lr: 5.0e-4
  gamma: 0.99
  lmbda: 0.95
  clip_epsilon: 0.2
  entropy_coef: 0.001
  critic_coef: 0.5
  epochs: 6
  minibatch_size: 512
  max_grad_norm: 0.5
  deliberation_cost: 0.01     # PPOC: margin that makes switching options cost something
  option_entropy_coef: 0.01
fp:
  max_rounds: 2               # N macro-iterations: one R-phase long enough for R2 to learn its contact reaction,
                              # then one C-phase in which C1 learns to lean on it (docs/research_log.md, Making R2 learn)
  epsilon: 10.0               # stop when |V^i(s0) - V^{i-1}(s0)| <= epsilon (the paper's value), read as: the
                              # 95% interval of V^i - V^{i-1} (V: mean of a phase's last 3 batches, its standard
                              # error from them) lies inside +-epsilon; the bare |V^i - V^{i-1}| <= epsilon, which
                              # V's noise (std 7-16 between batches) meets by chance, was retired
  phase_epsilon: [1.0, 1.0]   # a phase ends when its episode-reward change stays below this (R2, C1) ...
  phase_patience: 3           # ... for this many consecutive iterations
  phase_budget_frames: [450000, 450000]   # or when it has used this many env steps (R2, C1); R2's 150k left
                              # its output at u2 = 0.5 +- 0.01 whatever the contact; a C-phase of 450k instead
                              # of 150k won on the probe tasks (docs/research_log.md, Making R2 learn)
  first_player: R2
  eval_frames: 40000          # frozen evaluation of (pi1^0, pi2^0) that gives V^0
curriculum_success: 0.8       # rolling success rate that moves to the next (smaller) accepting radius
