seed: 0
stage: fictitious_play
run_dir: results/probes/robust_kf375_25_r8_seed0
device: cpu
env:
  scenario: train
  actuation: cpg
  control_dt: 0.1
  physics_dt: 0.01
  episode_steps: 1000
  num_threads: 1
  contact_scale: 1.0
  obstacle_sensing_range: 1.0
  failures_end_tasks: true
  robot:
    n_links: 4
    segments_per_link: 2
    link_length: 0.1
    body_length: 0.06
    body_width: 0.04
    body_height: 0.03
    body_mass: 0.1
    link_mass: 0.04
    bend_stiffness: 0.5
    bend_damping: 0.02
    armature: 0.0005
    wheel_radius: 0.012
    wheel_friction: 1.0
    shell_friction: 0.3
    skin_friction: 1.0
    wheels_touch_obstacles: false
    wheel_damping: 0.0001
    pneumatics:
      lag: 0.08
      max_torque: 0.2
      saturation: 2.0
      noise_std: 0.03
  cpg:
    tau_r: 0.7696
    tau_a: 1.7728
    a: 4.6062
    b: 10.0355
    w_head: 0.7844
    w_tail: 8.8669
    kf_min: 0.25
    kf_max: 1.0
    output_gain: 12.0
  obstacles:
    enabled: true
    layout: grid
    rows: 3
    cols: 3
    spacing: 0.08
    row_spacing: null
    count: 9
    min_gap: 0.08
    extent:
    - 0.6
    - 0.6
    width: 0.3
    radius: 0.02
    noise_std: 1.0
    noise_clip: 0.01
    field_position: 0.5
  goal:
    distance: 1.5
    angle_min_deg: 0.0
    angle_max_deg: 60.0
    accept_radii:
    - 0.3
    - 0.2
    - 0.1
    level: 2
  reward:
    w_goal: 1.0
    w_att: 1.0
    w_rep: 1.0
    k_att: 1.0
    k_rep: 1.0e-06
    rho_0: 0.06
    terms: {}
  event:
    detection_distance: 0.08
  jam:
    v0: 0.02
    jam_time: 0.3
    starvation_time: 0.9
    missing_steps: 60
  sensors: {}
  physics:
    backend: mujoco
    device: cpu
    nconmax: 32
    njmax: 128
  randomize:
    enabled: false
    lag:
    - 0.04
    - 0.25
    shell_friction:
    - 0.3
    - 1.0
    wheel_friction:
    - 0.7
    - 1.3
    link_mass:
    - 0.8
    - 1.25
    max_torque:
    - 0.16
    - 0.24
    noise_std:
    - 0.0
    - 0.06
    touch_noise:
    - 0.0
    - 0.01
    touch_threshold:
    - 0.03
    - 0.1
    push_speed:
    - 0.05
    - 0.15
    push_rate: 0.0
    log_uniform:
    - lag
    - link_mass
controller:
  name: contact_aware
  _target_: null
  params: {}
  hidden: 128
  layers: 4
  kf_options:
  - 0.375
  - 0.25
  - 1.0
  init_log_std: -2.0
  r2_init_log_std: -0.7
  c1_min_termination: 0.02
  r2_reflex_gain: -1.5
  c1_extra_inputs:
  - cpg_output
  mixing:
    w1: 0.5
    w2: 0.5
algo:
  ppo:
    lr: 0.0005
    gamma: 0.99
    lmbda: 0.95
    clip_epsilon: 0.2
    entropy_coef: 0.001
    critic_coef: 0.5
    epochs: 6
    minibatch_size: 512
    max_grad_norm: 0.5
    deliberation_cost: 0.0
    option_entropy_coef: 0.1
  fp:
    max_rounds: 8
    epsilon: 10.0
    phase_epsilon:
    - 1.0
    - 1.0
    phase_patience: 3
    phase_budget_frames:
    - 450000
    - 450000
    first_player: R2
    eval_frames: 40000
  curriculum_success: 0.8
budget:
  name: paper
  num_envs: 32
  frames_per_batch: 4096
  pretrain_frames: 1500000
  vanilla_frames: 1500000
  train_frames: 1500000
  checkpoint_every: 10
  eval_tests: 100
  eval_max_steps: 1200
collector:
  name: local
  workers: 2
  cpus_per_worker: 1
  address: null
  num_cpus: null
  object_store_mb: 200
logger:
  name: csv
  project: snakerl
scenarios:
  free: free
  train: train_randomized
  test: test
tests: null
out: null
versus: null
steps: null
grid:
  lag:
  - 0.04
  - 0.08
  - 0.15
  - 0.25
  friction:
  - 0.3
  - 0.6
  - 1.0
resume: force
format: null
check: false
