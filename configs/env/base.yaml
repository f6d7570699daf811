# Everything the scenarios share. Values marked ASSUMPTION are not given by the paper.
defaults:
  - env_schema
  - _self_

scenario: free
actuation: cpg          # cpg: action = (u^e for n links, K_f); direct: n chamber commands (vanilla PPO)
control_dt: 0.1         # s per control step. ASSUMPTION: fine enough for the 300 ms jam window
physics_dt: 0.01        # s per MuJoCo step; CPG and pneumatics integrate at this rate too
episode_steps: 1000     # 100 s per episode; tasks (goals) follow one another inside it
num_threads: 2          # MuJoCo rollout threads
physics:                # the engine (docs/physics_backends.md)
  backend: mujoco       # mujoco: MuJoCo's C engine, float64; warp: mujoco_warp, all snakes in one batch, float32
  device: cpu           # warp: the Warp device, cpu or cuda[:N]
  nconmax: 32           # warp: contacts allocated per snake (its 10 wheels on the ground, the rest for posts)
  njmax: 128            # warp: constraint rows per snake (4 per contact with the pyramidal cone)
contact_scale: 1.0      # N. zeta_15:24 = tanh(f / contact_scale). ASSUMPTION (paper: "pre-processed")
obstacle_sensing_range: 1.0   # m, zeta_25 is clipped to this. ASSUMPTION

robot:
  n_links: 4
  segments_per_link: 2  # capsules per soft link, joined by segments_per_link + 1 hinges
  link_length: 0.10     # m. ASSUMPTION (the paper gives no dimensions)
  body_length: 0.06     # m, rigid body. ASSUMPTION
  body_width: 0.04      # m. ASSUMPTION: narrower than the 0.08 m gaps of the obstacle field
  body_height: 0.03     # m. ASSUMPTION
  body_mass: 0.10       # kg. ASSUMPTION
  link_mass: 0.04       # kg per soft link. ASSUMPTION
  bend_stiffness: 0.5   # N m/rad per hinge: a full-pressure link bends about 3 x 0.2/0.5 = 1.2 rad. ASSUMPTION
  bend_damping: 0.02    # N m s/rad per hinge. ASSUMPTION
  armature: 0.0005      # keeps the light chain stable at physics_dt 10 ms
  wheel_radius: 0.012   # m
  wheel_friction: 1.0   # Coulomb coefficient of wheel sliding (sideways) on the ground; rolling is free. ASSUMPTION
  # Contact with the posts, per surface (the posts carry friction 0, so the snake's surface decides; MuJoCo
  # takes the larger value of the two geoms; condim 3: sliding friction only). Before these were set, every
  # contact used MuJoCo's default mu = 1.0. Sensitivity to them: results/sensitivity/.
  shell_friction: 0.3   # rigid 3D-printed bodies and wheels: static mu of printed PLA 0.12-0.38 (Santana,
                        # Lino Alves, Sabino Netto, Proc. IMechE L, 2020, doi:10.1177/1464420720978997)
  skin_friction: 1.0    # silicone links: dry silicone on hard surfaces mu >= 1 (TNO, Tribology Transactions 53);
                        # adhesion-dominated (Persson, Tribology Letters 2016)
  wheels_touch_obstacles: false  # the model's sphere wheels stick out 12 mm beyond the shell, where no touch
                        # site can see them (a touch sensor counts only its own body's geoms): with true, a post
                        # meeting a wheel pushes the snake unsensed (tests/test_robot.py fails), which the paper's
                        # sensor layout (A-D on each body's sides) does not have. The wheels stand in for the
                        # rolling contact under the body; the shell is the outline that meets the posts.
  wheel_damping: 0.0001
  pneumatics:
    lag: 0.08           # s, first-order pressure time constant. ASSUMPTION ("delayed"). No figure for this robot
                        # was found; the one published step response found (PneuNet, proportional valve: slowest
                        # 0 -> 8 kPa response 0.7 s, Wang et al., Adv. Intell. Syst. 2022) bounds it at about
                        # 0.3 s (10-90% rise = 2.2 tau); the authors' modules switch solenoid valves directly,
                        # "faster response rates" (Luo et al., Soft Robotics 2017). Sensitivity: results/sensitivity/
    max_torque: 0.2     # N m per hinge at full pressure. ASSUMPTION
    saturation: 2.0     # torque ~ tanh(2 p) / tanh(2). ASSUMPTION ("nonlinear")
    noise_std: 0.03     # pressure noise, fraction of full pressure. ASSUMPTION ("stochastic")

cpg:
  # Matsuoka parameters as a third-party repository attributes to Table II of the authors' 2023 journal
  # paper (not checked against the primary source). With coupling[j, i] = w_ji, the strong weight must come
  # from the TAIL-side neighbour for link i+1 to lag link i by about 60 deg (a head-to-tail wave that drives
  # the snake forward); with the weights the other way round the wave runs tail to head.
  tau_r: 0.7696
  tau_a: 1.7728
  a: 4.6062
  b: 10.0355
  w_head: 0.7844        # inhibition from oscillator i-1
  w_tail: 8.8669        # inhibition from oscillator i+1
  kf_min: 0.25          # period 0.9 s
  kf_max: 1.0           # period 3.6 s (the period is proportional to K_f)
  output_gain: 12.0     # chamber command = clip(gain psi, -1, 1); psi's amplitude is about 0.12

obstacles:
  enabled: true
  rows: 3
  cols: 3
  spacing: 0.08         # m: the paper's "base distance", read as the free gap between cylinder surfaces. ASSUMPTION
  radius: 0.02          # m (paper)
  noise_std: 1.0        # the paper's N(0, 1) per coordinate ...
  noise_clip: 0.01      # ... clipped to +-0.01 m (so nearly always +-0.01)
  field_position: 0.5   # field centre at this fraction of the way from start to goal. ASSUMPTION

goal:
  distance: 1.5         # m
  angle_min_deg: 0.0    # deviation angle U(min, max), to either side at random
  angle_max_deg: 60.0
  accept_radii: [0.3, 0.2, 0.1]   # l_k of the curriculum, m. ASSUMPTION
  level: 0              # index of the accepting radius in force (the curriculum moves it)

reward:                 # R = w_goal R_goal + w_att R_att + w_rep R_rep. ASSUMPTION: all constants
  w_goal: 1.0
  w_att: 1.0
  w_rep: 1.0
  k_att: 1.0
  k_rep: 1.0e-6
  rho_0: 0.06           # m from the cylinder surface

sensors: {}            # extra observations beyond the paper's, by name: {imu: null} (snakerl.robot.sensors) or
                       # {name: importable.path} for a Sensor outside the package; no trained policy reads them

event:
  detection_distance: 0.08   # D, m from the head to the nearest cylinder surface. ASSUMPTION

jam:
  v0: 0.02              # m/s (paper)
  jam_time: 0.3         # s (paper)
  starvation_time: 0.9  # s jammed (paper)
  missing_steps: 60     # steps (paper)
  # "Head joint jammed and linear velocity below v0 over 300 ms", read as (snakerl.env.task): the head touched a
  # post within the last jam_time and the goal-direction velocity averaged over jam_time + starvation_time (one
  # gait cycle at the fastest K_f) is below v0 — the paper's "linear velocity" is the goal-direction one (its
  # missing rule), and a wedged snake's wave keeps both its velocity and its head contact flickering within every
  # cycle. Two other readings were measured and retired (docs/research_log.md, "Retired from the core").

randomize:              # per-snake domain randomisation, drawn at each snake's reset (snakerl.env.randomize,
                        # docs/robustness.md). Off: the nominal world above, bit for bit. A range [low, high] is
                        # drawn uniformly (log-uniformly for the names in log_uniform); null keeps the nominal value.
  enabled: false
  lag: [0.04, 0.25]     # s: the robustness map's lag axis (0.3 s bounds it, see pneumatics.lag)
  shell_friction: [0.3, 1.0]   # snake-post friction (the posts carry 0): printed PLA up to silicone's mu
  wheel_friction: [0.7, 1.3]   # wheel-ground friction, +-30% about 1.0
  link_mass: [0.8, 1.25]       # scale of each soft link's mass and inertia, one draw per link
  max_torque: [0.16, 0.24]     # N m, +-20% about pneumatics.max_torque
  noise_std: [0.0, 0.06]       # chamber pressure noise, from none to twice pneumatics.noise_std
  touch_noise: [0.0, 0.01]     # N, std of Gaussian noise on each touch reading (clipped at 0)
  touch_threshold: [0.03, 0.1] # N: a touch reading at or below it reads 0, a dead band above the noise (3 std)
  push_speed: [0.05, 0.15]     # m/s, lateral velocity change of a push, drawn per episode
  push_rate: 0.0        # pushes per second and snake (0: none), each to a random side at a control step's start
  log_uniform: [lag, link_mass]
