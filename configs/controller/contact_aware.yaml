# C1 (option-critic PPOC-CPG) + R2 (event-triggered regulator) + the linear tonic mixer (eq. 4).
defaults:
  - controller_schema
  - _self_

name: contact_aware
hidden: 128             # the paper: 4-layer networks with 128x128 hidden units, actor and critic
layers: 4
kf_options: [0.25, 0.5, 1.0]   # one K_f per option of C1. ASSUMPTION (the paper gives no list)
init_log_std: -2.0              # tonic noise std 0.14 (u +-0.03): the gait turns hard at |u - 0.5| = 0.1
r2_init_log_std: -0.7           # R2's own initial noise, std 0.5 (a fresh R2 only; C1's comes from its checkpoint);
                                # null: init_log_std. With 0.14 R2 never left u2 = 0.5 (docs/research_log.md, Making R2 learn)
c1_min_termination: 0.02        # while sampling, C1's option ends with probability max(beta, this): keeps every
                                # option's Q current once beta has gone to 0 (docs/research_log.md, C1's options)
r2_reflex_gain: -1.5            # R2's head mean + k (-tanh f1), k learned from this (< 0: the head turns towards
                                # the touched side); null: no such term, the paper's R2, and every run before this
                                # (docs/research_log.md, An R2 that starts from a reflex; chosen on probe tasks, "Does the shared reward pay")
c1_extra_inputs: []             # env keys C1 reads after its own: a sensor of env.sensors, cpg_output, contact, ...
                                # (a C1 trained without them loads with their weights at 0: snakerl/controllers/c1.py)
mixing:
  w1: 0.5               # u = w1 u1 + w2 u2 on triggered steps; w1 + w2 = 1, both > 0. ASSUMPTION
  w2: 0.5
