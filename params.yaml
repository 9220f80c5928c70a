# params.yaml: every number a user may change, with its unit. Loaded and validated
# once by quad.config (unknown keys, wrong types and out-of-range values are errors).

robot:                              # the robot and the MPC's model of it (docs/robots.md)
  model: go2                        # go2 | a1 (packaged) | the path of an MJCF file
  files_dir: quad/robot             # the folder of the MJCF and all it includes (DVC's dependency; docs/robots.md)
  names:                            # how the MJCF names what the controller needs (Unitree's, Menagerie's)
    legs: [FL, FR, RL, RR]          # the file's names of front-left, front-right, rear-left, rear-right
    parts: [hip, thigh, calf]       # the file's names of the abduction, hip and knee joints
    joint: "{leg}_{part}_joint"
    foot_site: "{leg}_foot"         # added at the foot sphere's centre when the file has none
  stand_joint_rad: [0.0, 0.9, -1.8] # hip, thigh, calf: the standing pose the feet are placed from
  mass_kg: 15.098                   # the SRBD figures: Table I of the paper; null: derived from the MJCF
  com_B_m: [-0.01, 0.0, -0.021]     # COM in the trunk frame
  inertia_B_kgm2: [0.19, 0.49, 0.53]
  joint_damping_Nms_per_rad: 2.0    # fed forward at the planned joint velocity (the MJCF's damping)

sim:
  control_tick_s: 0.0018            # 13 ticks = one MPC step of 0.0234 s
  physics_steps_per_tick: 1
  settle_s: 0.0                     # standing time before t = 0, not recorded
  fall_height_m: 0.15               # trunk origin below this: fall
  fall_tilt_rad: 0.8                # |roll| or |pitch| above this: fall
  initial_joint_noise_rad: 0.0      # std of seeded noise on the initial joint angles
  disturbance:                      # perturbations the MPC's model does not see (README); all off
    payload_kg: 0.0                 # point mass on the trunk
    payload_offset_B_m: [0.0, 0.0, 0.0]   # where, trunk frame, from the trunk origin
    friction_coefficient: 0.0       # feet and floor sliding friction; 0: the MJCF's (0.8 at the feet)
    push_impulse_Ns: 0.0            # horizontal impulse on the trunk
    push_time_s: 1.0                # push start, s from t = 0
    push_duration_s: 0.05           # window; force = impulse / window
    push_direction_deg: 90.0        # world xy, from +x toward +y
    push_random_direction: false    # true: direction ~ U[0, 360) deg from the rollout's seed
    payload_at_s: 0.0               # payload put on at this time (0: from the start)
    payload_off_s: 0.0              # and taken off at this time (0: never)

control:
  stance: wbic                      # wbic: whole-body impulse control (default, README) | jtf: tau = J^T R^T f (eq. 14)
  load_estimator:                   # online payload estimate (docs/adaptive.md)
    window_cycles: 1                # mean over the last gait cycle: the gait's ripple cancels
    tau_s: 0.1                      # then a first-order low-pass

gait:
  kind: trot                        # trot | pace | bound | stand
  cycle_segments: 10                # MPC steps per gait cycle (0.234 s)
  stance_segments: 5                # MPC steps of stance per foot and cycle

swing:
  apex_height_m: 0.07
  raibert_gain_s: 0.03
  foothold_max_offset_m: 0.15
  kp_B_N_per_m: [700.0, 700.0, 150.0]
  kd_B_Ns_per_m: [7.0, 7.0, 7.0]

stance:                             # gains of the ground-force controllers (the one in use: control.stance)
  kd_N_s_per_m: 2.0                 # jtf: light damping of stance-foot velocity
  wbic:                             # gains of the order of the MIT Cheetah software's (README)
    kp_orientation: 100.0           # 1/s^2
    kd_orientation: 10.0            # 1/s
    kp_position: 100.0              # 1/s^2
    kd_position: 10.0               # 1/s
    kp_swing: 500.0                 # 1/s^2
    kd_swing: 10.0                  # 1/s
    weight_floating_base: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]
    weight_reaction_force: 1.0
    kp_joint_Nm_per_rad: [3.0, 3.0, 3.0]
    kd_joint_Nms_per_rad: [1.0, 0.2, 0.2]
    pinv_damping: 1.0e-6
    max_qp_iterations: 50           # active-set iterations of the relaxation QP

mpc:
  horizon_steps: 15                 # Table I
  step_s: 0.0234                    # Table I
  desired_height_m: 0.27            # COM height
  friction_coefficient: 0.6
  force_z_min_N: 0.0
  force_z_max_N: 150.0
  r_weight: 1.0e-5
  position_error_clamp_m: 0.1
  qp_solver: daqp                   # daqp (dense dual active set, exact) | osqp (ADMM, the earlier solver)
  adapt_mass: false                 # true: the SRBD mass follows the online payload estimate
  adapt_inertia: true               # and with it the inertia, by the same ratio (docs/adaptive.md)
  daqp:                             # bench/bench_qp.py: the choice and its accuracy (README)
    primal_tol: 1.0e-6
    dual_tol: 1.0e-12
    iter_limit: 1000
    row_rounds: 4                   # solves on the violated rows (growing) before one on all rows (qp.py)
  osqp:
    eps_abs: 1.0e-3
    eps_rel: 1.0e-3
    rho: 0.1
    max_iter: 200
    adaptive_rho_interval: 25
    scaling: 0
    check_termination: 5
  q_sets:
    manual:                         # Table II's Q_1..Q_12 in eq. 6 order: the reading the evidence supports (README)
      {roll: 30, pitch: 30, yaw: 400, px: 70, py: 70, pz: 50, wx: 100, wy: 100, wz: 100, vx: 7, vy: 7, vz: 1}
    reference_jtf:                  # the same search under control.stance = jtf (README)
      {roll: 25, pitch: 100, yaw: 30, px: 90, py: 30, pz: 16.67, wx: 3, wy: 3, wz: 9, vx: 5, vy: 5, vz: 0.3333}
    manual_tables_order:            # the other reading: Table II in the order of Tables III/V (p, v, rpy, w)
      {px: 30, py: 30, pz: 400, vx: 70, vy: 70, vz: 50, roll: 100, pitch: 100, yaw: 100, wx: 7, wy: 7, wz: 1}
    reference:                      # hand-tuned here: studies/tune_reference_q.py (README)
      {roll: 25, pitch: 33.33, yaw: 3.333, px: 30, py: 10, pz: 20, wx: 9, wy: 3, wz: 9, vx: 1.667, vy: 5, vz: 1.0}
    reference_a1:                   # robot.model a1 (quad sim --robot a1): the same search on the A1 (docs/robots.md)
      {roll: 100, pitch: 8.332, yaw: 3.333, px: 60, py: 5, pz: 10, wx: 2.25, wy: 6, wz: 18, vx: 3.334, vy: 10, vz: 1}
    reference_a1_bound:             # the A1 bounding, |vy| <= 0.3 m/s: 15/15 (docs/robots.md)
      {roll: 50, pitch: 8.335, yaw: 3.333, px: 15, py: 10, pz: 100, wx: 2.25, wy: 0.375, wz: 0.5625, vx: 0.4168,
       vy: 0.625, vz: 20}
    reference_a1_pace:              # the A1 pacing, |vy| <= 0.3 m/s: 15/15 (docs/robots.md)
      {roll: 100, pitch: 2.777, yaw: 89.99, px: 33.33, py: 15, pz: 10, wx: 0.25, wy: 18, wz: 100, vx: 3.334,
       vy: 10, vz: 1}
    reference_pace:                 # gait.kind pace: the same search, the height weighted (docs/controller.md, "Gaits")
      {roll: 12.5, pitch: 16.67, yaw: 0.2083, px: 30, py: 2.5, pz: 100, wx: 2.25, wy: 0.75, wz: 2.25, vx: 1.667,
       vy: 1.25, vz: 5}
    reference_bound:                # gait.kind bound, |vy| <= 0.3 m/s (docs/controller.md, "Gaits")
      {roll: 50, pitch: 33.34, yaw: 0.8332, px: 15, py: 5, pz: 100, wx: 1.125, wy: 0.375, wz: 1.125, vx: 1.667,
       vy: 0.625, vz: 5}

estimation:                         # what the controller is told of the robot (docs/estimation.md)
  mode: truth                       # truth: the simulator's state (the study as it was) | estimator: sensors + Kalman filter
  contact: schedule                 # feet trusted as standing: schedule (the gait's) | schedule_and_force (and pressing)
  contact_force_N: 20.0             # a foot sensor above this reads as contact (schedule_and_force)
  contact_ramp: 0.2                 # a foot's trust ramps up over the first and down over the last 20 % of its stance
  stance_foot_height_m: 0.010       # a standing foot's centre above the ground: the 22 mm sphere sinks 12 mm (measured)
  accel_noise_mps2: 2.0             # process noise, base acceleration (1 sigma)
  position_noise_m: 1.0e-4          # process noise per tick, base position
  stance_foot_noise_m: 1.0e-4       # per tick, a standing foot (slip)
  swing_foot_noise_m: 0.01          # per tick, a swinging foot
  kinematic_position_noise_m: 0.002 # a foot's position from leg kinematics
  kinematic_velocity_noise_mps: 0.05  # a stance foot's zero horizontal velocity
  kinematic_velocity_z_noise_mps: 0.5 # and vertical: the soft contact lets a loaded foot sink and rise (docs)
  foot_height_noise_m: 0.002        # a stance foot's height on the ground
  swing_noise_scale: 100.0          # a swing foot's measurement sigmas, multiplied
  initial_position_std_m: 0.01
  initial_velocity_std_mps: 0.1

sensors:                            # simulated sensors, one reading a control tick (docs/estimation.md: figures, sources)
  gyro_noise_radps_per_sqrthz: 2.4e-4   # 0.014 deg/s/sqrt(Hz): a MEMS IMU of the BMI088 class
  gyro_bias_std_radps: 0.003        # left after a standstill calibration
  gyro_bias_walk_radps_per_sqrts: 1.0e-4
  accel_noise_mps2_per_sqrthz: 1.7e-3   # 175 ug/sqrt(Hz)
  accel_bias_std_mps2: 0.05
  accel_bias_walk_mps2_per_sqrts: 1.0e-3
  imu_tilt_noise_rad: 0.002         # the IMU's own roll and pitch (gravity-referenced: no drift)
  imu_yaw_drift: true               # its yaw integrates the gyroscope's z bias (no magnetometer)
  encoder_resolution_rad: 3.0e-5    # a 15-bit rotor encoder through a 6.33:1 reduction
  joint_velocity_noise_radps: 0.05
  joint_torque_noise_Nm: 0.2
  foot_force_noise_N: 2.0
  foot_force_offset_N: 5.0          # zero offset, drawn per foot in +-this
  motor_no_load_speed_radps: [30.0, 30.0, 15.6]   # hip, thigh, calf (the same motor through 1.92x the reduction)

latency:                            # delays, in whole control ticks (rounded): sensors -> controller -> motors
  sensor_ms: 1.8
  motor_ms: 1.8

recording:                          # MCAP logging rate, in control ticks between logged steps
  collection_every_ticks: 13        # one MPC step: 45,000 x 2 s rollouts stay under 2 GB
  single_run_every_ticks: 1         # quad sim --mcap / --rrd
  foxglove_in_collections: false    # Foxglove transform and arrow channels in collection shards (x2 size)

controller_report:                  # stage `controller_report`: the walking tables of the README
  q_sets: [reference, manual, reference_jtf]
  stance_kinds: [wbic, jtf]
  duration_s: 10.0
  vx_mps: [-0.7, -0.35, 0.0, 0.35, 0.7]
  vy_mps: [-0.6, -0.3, 0.0, 0.3, 0.6]
  gaits: [pace, bound]              # walked too, under WBIC, each with its Q set (the bound refuses |vy| > 0.3)
  gait_q_sets: [reference_pace, reference_bound]
  workers: 0                        # 0: one process per core

collect:                            # stage `collect`: §IV-A of the paper
  rollouts: 45000
  duration_s: 2.0                   # rounded to whole gait cycles: 9 x 0.234 s = 2.106 s
  seed: 0
  q_range: [0.1, 100.0]
  vx_range_mps: [-0.7, 0.7]
  vy_range_mps: [-0.6, 0.6]
  shard_size: 250                   # rollouts per MCAP shard: the unit of work and of resume
  executor: local                   # local | ray
  workers: 0                        # 0: one per core (local) / all CPUs of the cluster (ray)
  ray_address: ""                   # "": start a local Ray; "auto" or "ray://HOST:10001": join a cluster
  ray_connect_timeout_s: 30.0       # joining ray_address gives up after this long (exit 2, one line)
  max_in_flight_per_worker: 2
  max_retries: 2                    # a shard whose worker died is run again at most this often

dataset:                            # stage `dataset`: §IV-B
  seed: 0
  val_fraction: 0.1
  test_fraction: 0.1

train:                              # stage `train`: §III-A, §IV-C (24 -> 4 x 256 ReLU -> 13 sigmoid)
  hidden_layers: 4
  hidden_units: 256
  learning_rate: 1.0e-3
  weight_decay: 0.0
  batch_size: 256
  max_epochs: 300
  patience: 20
  seed: 0
  threads: 2                        # members train min(threads, ensemble) at a time, one process each (quad.study.train)
  include_fallen: true
  ensemble: 5                       # networks, member k with seed train.seed + k (member 0: data/model.npz)

grid:                               # stage `grid`: §IV-D
  step_mps: 0.1
  vx_range_mps: [-0.7, 0.7]
  vy_range_mps: [-0.6, 0.6]

optimise:                           # stage `optimise`: §IV-E
  objective: match_best             # match_best (the paper) | composite
  initial_q_set: manual
  iterations: 1000
  learning_rate: 0.02
  smoothness_weight: 0.01
  q_range: [0.1, 100.0]
  uncertainty_weight: 0.0           # pessimism x the members' std: 0 validated best of 0-4 (studies/uncertainty_weight.py, README)

validate:                           # stage `validate`: §IV-F
  duration_s: 2.0
  baselines: [manual, reference]
  paper_nodes_vx_mps: [0.7, 0.0]
  paper_nodes_vy_mps: [0.0, 0.2]
  workers: 0
  seeds: 10                         # rollouts per method and node, paired by seed across methods
  seed: 0
  initial_joint_noise_rad: 0.02     # composite spread 1.8-3.1 % (std/mean) at 3 nodes, no falls (README)

baselines:                          # stage `baselines`: tuners with the collection's rollouts per node
  tuners: [dataset_best, random, cmaes, bo]
  budget: 271                       # rollouts per node and tuner: the refined method's (45,000 + 7,800) / 195, rounded
  nodes_vx_mps: [-0.7, -0.3, 0.0, 0.3, 0.7]   # 5 x 5 nodes, the paper's (0.7, 0) and (0, 0.2) among them
  nodes_vy_mps: [-0.6, -0.2, 0.0, 0.2, 0.6]
  bo_nodes: 2                       # BO only at the first 2 tuned nodes: the paper's (0.7, 0), (0, 0.2) (its GP is slow)
  seed: 0
  q_range: [0.1, 100.0]
  cmaes_population: 11              # 4 + 3 ln 12, the default for 12 dimensions
  cmaes_sigma: 1.15                 # on ln Q: a quarter of the range (ln 1000 / 6)
  bo_startup_trials: 20
  batch: 8                          # evaluations asked per round by random and BO
  workers: 0

profiles:                           # stage `profiles`: the Q schedule under commands that change over time
  names: [ramp, steps, figure8]     # built-ins of quad.sim.profile (README)
  baselines: [manual, reference]
  schedules: [refined, cmaes]       # run beside the optimised schedule: refined or a tuner of baselines.tuners (README)
  duration_s: 10.0
  seeds: 8                          # paired across methods
  seed: 0
  initial_joint_noise_rad: 0.02     # what makes seeds differ
  workers: 0
  payload_kg: 7.5                   # the load changes: put on at payload_at_s, or carried and taken off then (0: off)
  payload_at_s: 5.0                 # at sim.disturbance.payload_offset_B_m
  payload_profile: ramp             # the command profile walked meanwhile

robustness:                         # stage `robustness`: tuned Q vs baselines under sim.disturbance, one kind at a time
  baselines: [manual, reference]
  schedules: [refined, cmaes]       # as profiles.schedules: Q of these schedules at the command
  commands_vx_mps: [0.7, 0.0, 0.35, -0.35]   # the paper's two first
  commands_vy_mps: [0.0, 0.2, 0.3, 0.0]
  payload_kg: [0.0, 1.0, 2.5, 5.0]  # at sim.disturbance.payload_offset_B_m (0: the undisturbed reference)
  friction_coefficient: [0.3, 0.45, 0.6, 1.0]
  push_impulse_Ns: [5.0, 10.0, 20.0, 30.0]   # at sim.disturbance.push_time_s, direction ~ U[0, 360) deg per seed
  duration_s: 3.0                   # push at 1 s, 2 s to recover
  seeds: 6                          # paired across methods (bench/bench_robustness.py: <= 10 min on 2 cores)
  seed: 0
  initial_joint_noise_rad: 0.02
  workers: 0

refine:                             # stage `refine`: model-based refinement of the surrogate (README)
  rounds: 5
  per_node: 8                       # 195 nodes x 8 x 5 rounds = 7,800 rollouts
  kappa: 1.0                        # LCB: mean - kappa x ensemble std of the predicted composite
  objective: composite              # composite | match_best: composite won on a small configuration (README)
  ensemble: 5                       # members: the train stage's ensemble (more: bootstrap warm starts of it)
  random_starts: 10                 # per node, besides the tuned Q and the best seen (12 candidates, 8 kept)
  iterations: 30                    # Adam steps on ln Q per proposal round (0.05 x 30 crosses the trust region)
  learning_rate: 0.05
  trust_radius: 1.0                 # ln Q: a proposal stays within a factor e of its start, per element
  min_distance: 0.5                 # ln Q (Euclidean): proposals of a node kept apart
  epochs: 4                         # warm-start epochs per member and round (bench/bench_refine.py)
  train_learning_rate: 3.0e-4
  replay_rows: 8000                 # collection rows replayed per member and round, with every refinement row
  seed: 0
  shard_size: 250
  threads: 1                        # torch threads: 2 ran 100x slower than 1 on this loaded 2-core machine
  workers: 0

robust:                             # the robust study (docs/robust.md): rollouts under a distribution of disturbances
  disturbances:                     # each kind on with its probability, then uniform in its ranges; kinds independent
    payload:                        # a point mass on the trunk
      probability: 0.75
      mass_kg: [0.0, 10.0]
      offset_lo_B_m: [-0.1, -0.05, 0.0]   # the box it sits in: trunk frame, from the trunk origin
      offset_hi_B_m: [0.1, 0.05, 0.06]
    friction:                       # feet and floor sliding friction (else the MJCF's: 0.8 at the feet)
      probability: 0.5
      coefficient: [0.3, 1.0]
    push:                           # a horizontal impulse on the trunk, direction ~ U[0, 360) deg
      probability: 0.5
      impulse_Ns: [0.0, 30.0]
      time_s: [0.2, 1.5]            # start, from t = 0 (robust.collect.duration_s leaves time to recover)
      duration_s: 0.05
  collect:                          # stage `robust_collect`: collect's ranges and shards, its own size, seed, duration
    rollouts: 10000
    seed: 1
    duration_s: 3.0                 # 13 x 0.234 s = 3.04 s: a push up to 1.5 s has 1.5 s to be recovered from
  train:                            # stage `robust_train`: section train's network and schedule, one member
    fall_weight: 0.03               # the fall head's cross-entropy beside the norms' MSE (docs/robust.md: measured)
  tune:                             # stage `robust_tune`: Q per grid node under common disturbance draws
    objective: cvar                 # cvar | chance: measured against each other (docs/robust.md), cvar fell less
    samples: 64                     # draws per node, the same for every node and candidate
    seed: 0
    max_fall_probability: 0.02      # chance: mean predicted P(fall) over the draws at most this
    cvar_tail: 0.2                  # cvar: mean of the worst 20 % of the draws
    fall_cost: 5.0                  # cvar: a fall costs 5 x the manual Q's mean composite at the node
    yardstick: mean                 # a draw's composite / the manual Q's mean (mean) or / its own at the draw (draw)
    height_margin: 0.1              # guard: e_pz at most 10 % worse than the manual Q's
    norm_margin: 0.5                # guard: every norm at most 50 % worse than the manual Q's
    penalty_weight: 1000.0          # on the squared violations of the chance constraint and the guards
    iterations: 100                 # from reference: 100 steps kept it closer to what walks (docs/robust.md)
    learning_rate: 0.02
    initial_q_set: reference        # every node starts here (guards and yardstick: manual's); studies/robust_start.py
  refine:                           # stage `robust_refine`: simulate around the tuned Q, warm-start, re-tune
    rounds: 2
    per_node: 4                     # 195 nodes x 4 x 2 rounds = 1,560 rollouts, each under its own draw
    spread: 0.3                     # ln Q std of the 3 proposals around the tuned Q
    epochs: 10
    seed: 0
    workers: 0
  baselines:                        # stage `robust_baselines`: baselines' tuners on the robust objective
    budget: 59                      # rollouts per node and tuner: (10,000 collected + 1,560 refined) / 195 nodes
    seed: 0
    workers: 0
  validate:                         # stage `robust_validate`: every method under fixed conditions, paired seeds
    schedules: [refined]            # the nominal study's schedules beside robust, robust_refined and optimised
    baselines: [manual, reference]
    commands_vx_mps: [0.7, 0.0]     # the paper's two nodes
    commands_vy_mps: [0.0, 0.2]
    payload_kg: [2.5, 5.0, 7.5, 10.0]   # each alone, at an offset drawn per seed in the payload box
    friction_coefficient: [0.3, 0.45]
    push_impulse_Ns: [10.0, 20.0, 30.0]
    combined_payload_kg: 7.5        # payload + friction 0.3, and payload + a 20 N s push
    combined_friction_coefficient: 0.3
    combined_push_impulse_Ns: 20.0
    push_time_s: 1.0
    duration_s: 3.0
    seeds: 48                       # Wilson upper bound 7.4 % at no fall in 48
    seed: 0
    initial_joint_noise_rad: 0.02
    node_seeds: 16                  # and at each of the 25 tuned nodes: 16 paired draws from the distribution
    workers: 0
  offset:                           # stage `robust_offset`: robust schedule x exp(one log-Q offset), CMA-ES in simulation
    commands_vx_mps: [0.4, -0.4, 0.0, 0.55]   # tuned here, under every robust.validate condition, away from its commands
    commands_vy_mps: [0.0, 0.1, -0.3, -0.15]
    objective: worst                # the worst condition's mean composite ratio against manual (docs/robust.md)
    generations: 20
    population: 10
    sigma: 0.3
    seeds: 3                        # per command and condition: 4 x 12 x 3 = 144 rollouts a candidate
    seed: 9001
    workers: 0

adaptive:                           # the load-adaptation study (docs/adaptive.md)
  tune:                             # stage `adaptive_tune`: Q at each load level (docs/adaptive.md)
    loads_kg: [0.0, 2.5, 5.0, 7.5, 10.0]
    method: simulation              # robust schedule x exp(offset per level), CMA-ES in simulation; or surrogate
    load_input: estimate            # simulation: candidates follow the online estimate (as deployed); or known
    commands_vx_mps: [0.4, -0.4, 0.0, 0.55]    # simulation: tuned here, away from adaptive.validate's commands
    commands_vy_mps: [0.0, 0.1, -0.3, -0.15]
    generations: 25
    population: 10
    sigma: 0.3
    seeds: 3                        # 4 levels x 25 x 10 x 4 commands x 3 = 12,000 rollouts of adaptive.validate.duration_s
    seed: 0
    workers: 0
  validate:                         # stage `adaptive_validate`: the estimate, and Q / model / both / neither
    commands_vx_mps: [0.7, 0.0]     # the paper's two nodes
    commands_vy_mps: [0.0, 0.2]
    payload_kg: [0.0, 2.5, 5.0, 7.5, 10.0]   # on from the start, at an offset drawn per seed in the payload box
    duration_s: 3.0
    seeds: 48                       # paired across cases; Wilson upper bound 7.4 % at no fall in 48
    step_at_s: 2.0                  # the estimator's step test: payload put on at 2 s while walking
    step_duration_s: 5.0
    step_seeds: 16
    settle_tolerance_kg: 0.5
    profile: ramp                   # payload step (0 -> 7.5 kg at 5 s) and removal (7.5 kg -> 0) while walking it
    profile_payload_kg: 7.5
    profile_at_s: 5.0
    profile_duration_s: 10.0
    profile_seeds: 48
    seed: 0
    initial_joint_noise_rad: 0.02
    workers: 0

sensed:                             # the study behind the sensor boundary (docs/estimation.md)
  validate:                         # stage `sensed_validate`: robust_offset and the baselines, truth and estimator
    baselines: [manual, reference]  # robust.validate's commands, conditions, duration and joint noise
    seeds: 48
    seed: 0
    node_seeds: 8                   # at each of the 25 tuned nodes, nominal
    latency_ms: [0.0, 2.0, 5.0, 10.0]   # each way; served in whole ticks (0, 1, 3, 6 ticks of 1.8 ms)
    latency_seeds: 16
    workers: 0
