plots:
  - reports/train_loss.csv:
      x: epoch
      y: [train_loss, val_loss]
  - reports/sensed_latency.csv:
      x: latency_ms
      y: [falls, composite]
      title: Each Q under the estimator against the latency each way (falls of its rollouts, mean composite)
  - reports/robust_train_loss.csv:
      x: epoch
      y: [train_loss, val_loss]
      title: The robust surrogate's loss (walked norms' MSE + fall cross-entropy)
  - reports/baselines_curves.csv:
      x: rollouts
      y: best_so_far_mean
      title: Tuners' best composite so far (mean over nodes) against rollouts used
  - reports/refine_curves.csv:
      x: rollouts
      y: best_so_far_mean
      title: Refined method's best composite so far (mean over the baselines' nodes) against total rollouts per grid node
  - reports/validation_reductions.csv:
      template: scatter
      x: node_vx
      y: reduction_pct
      title: Per-node composite reduction of the network's Q (mean over validation seeds, %)

stages:
  check_params:
    # First: every other stage depends on its stamp, so `dvc repro` and `dvc exp run` stop on a
    # params.yaml that any stage would refuse before DVC removes any output (the stamp's content
    # does not depend on the values: a valid change reruns only the stages of the changed keys).
    cmd: python stages/check_params.py params.yaml data/params_checked.txt
    deps:
      - params.yaml
      - stages/check_params.py
      - quad/config
      - quad/__init__.py
      - quad/control/conditioning.py
      - quad/control/srbd.py
      - quad/float_paths.py
      - quad/robot/mjcf.py
      - ${robot.files_dir}         # the robot's MJCF and all it reads (params.yaml)
      - quad/robot/srbd.py
      - quad/sim/profile.py
      - quad/sim/profile_fields.py
      - quad/sources.py
      - quad/stage.py
      - quad/store/io.py
    outs:
      - data/params_checked.txt

  controller_report:
    cmd: python stages/controller_report.py params.yaml reports/controller.md reports/controller.json
    deps:
      - data/params_checked.txt
      - stages/controller_report.py
      - quad/config
      - quad/control
      - quad/robot
      - ${robot.files_dir}         # the robot's MJCF and all it reads (params.yaml)
      - quad/sim
      - quad/estimation
      - quad/__init__.py
      - quad/float_paths.py
      - quad/metrics.py
      - quad/sources.py
      - quad/stage.py
      - quad/store/io.py
      - quad/study/controller_report.py
    params:
      - robot
      - sim
      - estimation
      - sensors
      - latency
      - control
      - gait
      - swing
      - stance
      - mpc
      - controller_report.q_sets
      - controller_report.stance_kinds
      - controller_report.duration_s
      - controller_report.vx_mps
      - controller_report.vy_mps
      - controller_report.workers
    outs:
      - reports/controller.md:
          cache: false
    metrics:
      - reports/controller.json:
          cache: false

  collect:
    # data/rollouts is assembled from the untracked work folder data/.collect-work/<key>/ (key: what a
    # rollout is, quad.study.collect.work_key), which keeps every simulated shard across experiments
    # and interruptions; data/rollouts itself is an ordinary cached output (restored by dvc checkout).
    cmd: python stages/collect.py params.yaml data/rollouts data/.collect-work reports/collect.json reports/collect_run.json
    deps:  # = quad.sources.COLLECT_DEPS (tests/test_store.py)
      - data/params_checked.txt
      - stages/collect.py
      - quad/config/fields.py
      - quad/config/controller.py
      - quad/config/sensing.py
      - quad/config/load.py
      - quad/config/yaml_strict.py
      - quad/robot
      - ${robot.files_dir}         # the robot's MJCF and all it reads (params.yaml)
      - quad/control
      - quad/sim
      - quad/estimation
      - quad/recording/mcap_log.py
      - quad/recording/robot_meta.py
      - quad/recording/schema.py
      - quad/store/rollout_jobs.py
      - quad/columns.py
      - quad/float_paths.py
      - quad/__init__.py
      - quad/sources.py
      - quad/sampling.py
      - quad/parallel.py
      - quad/store/io.py
      - quad/store/lock.py
      - quad/store/shards.py
      - quad/study/collect.py
      - quad/stage.py
    params:
      - robot
      - sim
      - estimation
      - sensors
      - latency
      - control
      - gait
      - swing
      - stance
      # mpc but its named Q sets, which do not change a rollout (rollout_jobs.rollout_fingerprint)
      - mpc.horizon_steps
      - mpc.step_s
      - mpc.desired_height_m
      - mpc.friction_coefficient
      - mpc.force_z_min_N
      - mpc.force_z_max_N
      - mpc.r_weight
      - mpc.position_error_clamp_m
      - mpc.qp_solver
      - mpc.adapt_mass
      - mpc.adapt_inertia
      - mpc.daqp
      - mpc.osqp
      - recording.collection_every_ticks
      - recording.foxglove_in_collections
      - collect.rollouts
      - collect.duration_s
      - collect.seed
      - collect.q_range
      - collect.vx_range_mps
      - collect.vy_range_mps
      - collect.shard_size
    outs:
      - data/rollouts
    metrics:
      - reports/collect.json:
          cache: false
      - reports/collect_run.json:   # measurements of this run (wall times, hosts, shards kept)
          cache: false

  dataset:
    cmd: python stages/dataset.py params.yaml data/rollouts data/dataset.parquet
    deps:
      - data/params_checked.txt
      - stages/dataset.py
      - quad/config
      - quad/control
      - quad/robot
      - ${robot.files_dir}         # the robot's MJCF and all it reads (params.yaml)
      - quad/sim
      - quad/estimation
      - quad/__init__.py
      - quad/columns.py
      - quad/float_paths.py
      - quad/metrics.py
      - quad/parallel.py
      - quad/recording/mcap_log.py
      - quad/recording/robot_meta.py
      - quad/recording/schema.py
      - quad/sources.py
      - quad/stage.py
      - quad/store/io.py
      - quad/store/lock.py
      - quad/store/rollout_jobs.py
      - quad/store/shards.py
      - quad/study/dataset.py
      - data/rollouts
    params:
      - dataset.seed
      - dataset.val_fraction
      - dataset.test_fraction
      - mpc.step_s
      - mpc.desired_height_m
      - sim.control_tick_s
      - recording.collection_every_ticks
    outs:
      - data/dataset.parquet

  train:
    cmd: python stages/train.py params.yaml data/dataset.parquet data/model.npz data/ensemble reports/train.json
      reports/train_loss.csv
    deps:
      - data/params_checked.txt
      - stages/train.py
      - quad/config
      - quad/__init__.py
      - quad/columns.py
      - quad/control/conditioning.py
      - quad/control/srbd.py
      - quad/float_paths.py
      - quad/robot/mjcf.py
      - ${robot.files_dir}         # the robot's MJCF and all it reads (params.yaml)
      - quad/robot/srbd.py
      - quad/sources.py
      - quad/stage.py
      - quad/store/io.py
      - quad/store/lock.py
      - quad/study/train.py
      - quad/surrogate/ensemble.py
      - quad/surrogate/fitting.py
      - quad/surrogate/model_file.py
      - quad/surrogate/network.py
      - data/dataset.parquet
    params:
      - train.hidden_layers
      - train.hidden_units
      - train.learning_rate
      - train.weight_decay
      - train.batch_size
      - train.max_epochs
      - train.patience
      - train.seed
      - train.threads
      - train.include_fallen
      - train.ensemble
    outs:
      - data/model.npz
      - data/ensemble
    metrics:
      - reports/train.json:
          cache: false
    plots:
      - reports/train_loss.csv:
          cache: false

  grid:
    cmd: python stages/grid.py params.yaml data/dataset.parquet data/grid.parquet reports/figures/fig1_best_composite.png
    deps:
      - data/params_checked.txt
      - stages/grid.py
      - quad/config
      - quad/__init__.py
      - quad/columns.py
      - quad/control/conditioning.py
      - quad/control/srbd.py
      - quad/float_paths.py
      - quad/robot/mjcf.py
      - ${robot.files_dir}         # the robot's MJCF and all it reads (params.yaml)
      - quad/robot/srbd.py
      - quad/sources.py
      - quad/stage.py
      - quad/store/io.py
      - quad/study/grid.py
      - data/dataset.parquet
    params:
      - grid.step_mps
      - grid.vx_range_mps
      - grid.vy_range_mps
    outs:
      - data/grid.parquet
      - reports/figures/fig1_best_composite.png:
          cache: false

  optimise:
    cmd: python stages/optimise.py params.yaml data/grid.parquet data/ensemble data/optimised_q.parquet reports/optimise.json
    deps:
      - data/params_checked.txt
      - stages/optimise.py
      - quad/config
      - quad/__init__.py
      - quad/columns.py
      - quad/control/conditioning.py
      - quad/control/srbd.py
      - quad/float_paths.py
      - quad/robot/mjcf.py
      - ${robot.files_dir}         # the robot's MJCF and all it reads (params.yaml)
      - quad/robot/srbd.py
      - quad/sources.py
      - quad/stage.py
      - quad/store/io.py
      - quad/study/optimise.py
      - quad/surrogate/ensemble.py
      - quad/surrogate/model_file.py
      - quad/surrogate/network.py
      - data/grid.parquet
      - data/ensemble
    params:
      - optimise.objective
      - optimise.initial_q_set
      - optimise.iterations
      - optimise.learning_rate
      - optimise.smoothness_weight
      - optimise.q_range
      - optimise.uncertainty_weight
      - mpc.q_sets
      - mpc.desired_height_m
    outs:
      - data/optimised_q.parquet
    metrics:
      - reports/optimise.json:
          cache: false

  baselines:
    cmd: python stages/baselines.py params.yaml data/grid.parquet data/baselines reports/baselines_curves.csv
    deps:
      - data/params_checked.txt
      - stages/baselines.py
      - quad/config
      - quad/control
      - quad/robot
      - ${robot.files_dir}         # the robot's MJCF and all it reads (params.yaml)
      - quad/sim
      - quad/estimation
      - quad/__init__.py
      - quad/columns.py
      - quad/compare/paired_runs.py
      - quad/compare/stats.py
      - quad/float_paths.py
      - quad/methods/baselines.py
      - quad/methods/tuners.py
      - quad/metrics.py
      - quad/parallel.py
      - quad/recording/mcap_log.py
      - quad/recording/robot_meta.py
      - quad/recording/schema.py
      - quad/sampling.py
      - quad/sources.py
      - quad/stage.py
      - quad/store/io.py
      - quad/store/lock.py
      - quad/store/load_q_table.py
      - quad/store/q_table.py
      - quad/store/rollout_jobs.py
      - quad/store/shards.py
      - quad/study/dataset.py
      - quad/study/validate.py
      - data/grid.parquet
    params:
      - robot
      - sim
      - estimation
      - sensors
      - latency
      - control
      - gait
      - swing
      - stance
      - mpc
      - collect.seed
      - validate.duration_s
      - validate.paper_nodes_vx_mps
      - validate.paper_nodes_vy_mps
      - validate.seeds
      - validate.seed
      - validate.initial_joint_noise_rad
      - recording.collection_every_ticks
      - recording.foxglove_in_collections
      - baselines.tuners
      - baselines.budget
      - baselines.nodes_vx_mps
      - baselines.nodes_vy_mps
      - baselines.bo_nodes
      - baselines.seed
      - baselines.q_range
      - baselines.cmaes_population
      - baselines.cmaes_sigma
      - baselines.bo_startup_trials
      - baselines.batch
      - grid.step_mps
      - grid.vx_range_mps
      - grid.vy_range_mps
    outs:
      - data/baselines:
          persist: true
    plots:
      - reports/baselines_curves.csv:
          cache: false

  refine:
    cmd: >-
      python stages/refine.py params.yaml data/dataset.parquet data/grid.parquet data/ensemble
      data/optimised_q.parquet data/refined data/refined_q.parquet reports/refine.json reports/refine_curves.csv
    deps:
      - data/params_checked.txt
      - stages/refine.py
      - quad/config
      - quad/control
      - quad/robot
      - ${robot.files_dir}         # the robot's MJCF and all it reads (params.yaml)
      - quad/sim
      - quad/estimation
      - quad/__init__.py
      - quad/columns.py
      - quad/compare/paired_runs.py
      - quad/compare/stats.py
      - quad/float_paths.py
      - quad/methods/baselines.py
      - quad/methods/refine.py
      - quad/methods/refine_propose.py
      - quad/methods/refine_rollouts.py
      - quad/methods/tuners.py
      - quad/metrics.py
      - quad/parallel.py
      - quad/recording/mcap_log.py
      - quad/recording/robot_meta.py
      - quad/recording/schema.py
      - quad/sampling.py
      - quad/sources.py
      - quad/stage.py
      - quad/store/io.py
      - quad/store/lock.py
      - quad/store/load_q_table.py
      - quad/store/q_table.py
      - quad/store/rollout_jobs.py
      - quad/store/shards.py
      - quad/study/dataset.py
      - quad/study/optimise.py
      - quad/study/validate.py
      - quad/surrogate/bootstrap.py
      - quad/surrogate/ensemble.py
      - quad/surrogate/model_file.py
      - quad/surrogate/network.py
      - data/dataset.parquet
      - data/grid.parquet
      - data/ensemble
      - data/optimised_q.parquet
    params:
      - robot
      - sim
      - estimation
      - sensors
      - latency
      - control
      - gait
      - swing
      - stance
      - mpc
      - recording.collection_every_ticks
      - recording.foxglove_in_collections
      - collect.rollouts
      - collect.duration_s
      - train.batch_size
      - train.include_fallen
      - optimise.initial_q_set
      - optimise.iterations
      - optimise.learning_rate
      - optimise.smoothness_weight
      - optimise.q_range
      - optimise.uncertainty_weight
      - validate.paper_nodes_vx_mps
      - validate.paper_nodes_vy_mps
      - baselines.nodes_vx_mps
      - baselines.nodes_vy_mps
      - grid.step_mps
      - grid.vx_range_mps
      - grid.vy_range_mps
      - refine.rounds
      - refine.per_node
      - refine.kappa
      - refine.objective
      - refine.ensemble
      - refine.random_starts
      - refine.iterations
      - refine.learning_rate
      - refine.trust_radius
      - refine.min_distance
      - refine.epochs
      - refine.train_learning_rate
      - refine.replay_rows
      - refine.seed
      - refine.shard_size
      - refine.threads
    outs:
      - data/refined:
          persist: true
      - data/refined_q.parquet
    metrics:
      - reports/refine.json:
          cache: false
    plots:
      - reports/refine_curves.csv:
          cache: false

  validate:
    cmd: >-
      python stages/validate.py params.yaml data/optimised_q.parquet data/ensemble data/baselines/tuned_q.parquet
      data/baselines/curves.parquet data/validation reports/validation.md reports/validation.json
      reports/figures/validation reports/validation_reductions.csv data/refined_q.parquet data/refined/curves.parquet
    deps:
      - data/params_checked.txt
      - stages/validate.py
      - quad/config
      - quad/control
      - quad/recording
      - quad/robot
      - ${robot.files_dir}         # the robot's MJCF and all it reads (params.yaml)
      - quad/sim
      - quad/estimation
      - quad/__init__.py
      - quad/columns.py
      - quad/compare/paired_runs.py
      - quad/compare/stats.py
      - quad/float_paths.py
      - quad/methods/baselines.py
      - quad/methods/tuners.py
      - quad/metrics.py
      - quad/parallel.py
      - quad/sampling.py
      - quad/sources.py
      - quad/stage.py
      - quad/store/io.py
      - quad/store/lock.py
      - quad/store/load_q_table.py
      - quad/store/q_table.py
      - quad/store/rollout_jobs.py
      - quad/store/shards.py
      - quad/study/dataset.py
      - quad/study/grid.py
      - quad/study/validate.py
      - quad/study/validate_report.py
      - quad/surrogate/ensemble.py
      - quad/surrogate/model_file.py
      - quad/surrogate/network.py
      - data/optimised_q.parquet
      - data/ensemble
      - data/baselines/tuned_q.parquet
      - data/baselines/curves.parquet
      - data/refined_q.parquet
      - data/refined/curves.parquet
    params:
      - robot
      - sim
      - estimation
      - sensors
      - latency
      - control
      - gait
      - swing
      - stance
      - mpc
      - collect.seed
      - recording.single_run_every_ticks
      - validate.duration_s
      - validate.baselines
      - validate.paper_nodes_vx_mps
      - validate.paper_nodes_vy_mps
      - validate.seeds
      - validate.seed
      - validate.initial_joint_noise_rad
      - refine.rounds
      - refine.per_node
    outs:
      - data/validation
      - reports/validation_reductions.csv:
          cache: false
      - reports/validation.md:
          cache: false
      - reports/figures/validation:
          cache: false
    metrics:
      - reports/validation.json:
          cache: false

  profiles:
    cmd: >-
      python stages/profiles.py params.yaml data/optimised_q.parquet data/profiles
      reports/profiles.md reports/profiles.json reports/figures/profiles
      data/refined_q.parquet data/baselines/tuned_q.parquet
    deps:
      - data/params_checked.txt
      - stages/profiles.py
      - quad/config
      - quad/control
      - quad/robot
      - ${robot.files_dir}         # the robot's MJCF and all it reads (params.yaml)
      - quad/sim
      - quad/estimation
      - quad/__init__.py
      - quad/columns.py
      - quad/compare/paired_runs.py
      - quad/compare/stats.py
      - quad/float_paths.py
      - quad/methods/profiles.py
      - quad/methods/schedules.py
      - quad/metrics.py
      - quad/parallel.py
      - quad/sampling.py
      - quad/sources.py
      - quad/stage.py
      - quad/store/io.py
      - quad/store/lock.py
      - quad/store/load_q_table.py
      - quad/store/q_table.py
      - data/optimised_q.parquet
      - data/refined_q.parquet
      - data/baselines/tuned_q.parquet
    params:
      - robot
      - sim
      - estimation
      - sensors
      - latency
      - control
      - gait
      - swing
      - stance
      - mpc
      - profiles.names
      - profiles.baselines
      - profiles.schedules
      - baselines.tuners
      - baselines.nodes_vx_mps
      - baselines.nodes_vy_mps
      - baselines.bo_nodes
      - profiles.duration_s
      - profiles.seeds
      - profiles.seed
      - profiles.initial_joint_noise_rad
      - profiles.payload_kg
      - profiles.payload_at_s
      - profiles.payload_profile
    outs:
      - data/profiles
      - reports/profiles.md:
          cache: false
      - reports/figures/profiles:
          cache: false
    metrics:
      - reports/profiles.json:
          cache: false

  robustness:
    cmd: >-
      python stages/robustness.py params.yaml data/optimised_q.parquet data/robustness
      reports/robustness.md reports/robustness.json reports/figures/robustness.png
      data/refined_q.parquet data/baselines/tuned_q.parquet
    deps:
      - data/params_checked.txt
      - stages/robustness.py
      - quad/config
      - quad/control
      - quad/robot
      - ${robot.files_dir}         # the robot's MJCF and all it reads (params.yaml)
      - quad/sim
      - quad/estimation
      - quad/__init__.py
      - quad/columns.py
      - quad/compare/paired_runs.py
      - quad/compare/stats.py
      - quad/float_paths.py
      - quad/methods/robustness.py
      - quad/methods/schedules.py
      - quad/metrics.py
      - quad/parallel.py
      - quad/sampling.py
      - quad/sources.py
      - quad/stage.py
      - quad/store/io.py
      - quad/store/lock.py
      - quad/store/load_q_table.py
      - quad/store/q_table.py
      - data/optimised_q.parquet
      - data/refined_q.parquet
      - data/baselines/tuned_q.parquet
    params:
      - robot
      - sim
      - estimation
      - sensors
      - latency
      - control
      - gait
      - swing
      - stance
      - mpc
      - robustness.baselines
      - robustness.schedules
      - baselines.tuners
      - baselines.nodes_vx_mps
      - baselines.nodes_vy_mps
      - baselines.bo_nodes
      - robustness.commands_vx_mps
      - robustness.commands_vy_mps
      - robustness.payload_kg
      - robustness.friction_coefficient
      - robustness.push_impulse_Ns
      - robustness.duration_s
      - robustness.seeds
      - robustness.seed
      - robustness.initial_joint_noise_rad
    outs:
      - data/robustness
      - reports/robustness.md:
          cache: false
      - reports/figures/robustness.png:
          cache: false
    metrics:
      - reports/robustness.json:
          cache: false

  # The robust study (docs/robust.md): stages after the nominal paper study, which they leave alone.
  robust_collect:
    # As collect (the same work folder, keyed by what a rollout is and by the distribution), every
    # rollout under its own disturbance drawn from robust.disturbances.
    cmd: python stages/robust_collect.py params.yaml data/robust_rollouts data/.collect-work
      reports/robust_collect.json reports/robust_collect_run.json
    deps:  # = quad.sources.ROBUST_COLLECT_DEPS (tests/test_store.py)
      - data/params_checked.txt
      - stages/robust_collect.py
      - quad/config/fields.py
      - quad/config/controller.py
      - quad/config/sensing.py
      - quad/config/load.py
      - quad/config/yaml_strict.py
      - quad/robot
      - ${robot.files_dir}         # the robot's MJCF and all it reads (params.yaml)
      - quad/control
      - quad/sim
      - quad/estimation
      - quad/recording/mcap_log.py
      - quad/recording/robot_meta.py
      - quad/recording/schema.py
      - quad/store/rollout_jobs.py
      - quad/columns.py
      - quad/float_paths.py
      - quad/__init__.py
      - quad/sources.py
      - quad/sampling.py
      - quad/parallel.py
      - quad/store/io.py
      - quad/store/lock.py
      - quad/store/shards.py
      - quad/study/collect.py
      - quad/stage.py
      - quad/config/robust.py
    params:
      - robot
      - sim
      - estimation
      - sensors
      - latency
      - control
      - gait
      - swing
      - stance
      - mpc.horizon_steps
      - mpc.step_s
      - mpc.desired_height_m
      - mpc.friction_coefficient
      - mpc.force_z_min_N
      - mpc.force_z_max_N
      - mpc.r_weight
      - mpc.position_error_clamp_m
      - mpc.qp_solver
      - mpc.adapt_mass
      - mpc.adapt_inertia
      - mpc.daqp
      - mpc.osqp
      - recording.collection_every_ticks
      - recording.foxglove_in_collections
      - collect.q_range
      - collect.vx_range_mps
      - collect.vy_range_mps
      - collect.shard_size
      - robust.disturbances
      - robust.collect
    outs:
      - data/robust_rollouts
    metrics:
      - reports/robust_collect.json:
          cache: false
      - reports/robust_collect_run.json:
          cache: false

  robust_dataset:
    cmd: python stages/robust_dataset.py params.yaml data/robust_rollouts data/robust_dataset.parquet
    deps:
      - data/params_checked.txt
      - stages/robust_dataset.py
      - quad/config
      - quad/control
      - quad/robot
      - ${robot.files_dir}         # the robot's MJCF and all it reads (params.yaml)
      - quad/sim
      - quad/estimation
      - quad/__init__.py
      - quad/columns.py
      - quad/float_paths.py
      - quad/metrics.py
      - quad/parallel.py
      - quad/recording/mcap_log.py
      - quad/recording/robot_meta.py
      - quad/recording/schema.py
      - quad/sources.py
      - quad/stage.py
      - quad/store/io.py
      - quad/store/lock.py
      - quad/store/rollout_jobs.py
      - quad/store/shards.py
      - quad/study/dataset.py
      - data/robust_rollouts
    params:
      - dataset.seed
      - dataset.val_fraction
      - dataset.test_fraction
      - mpc.step_s
      - mpc.desired_height_m
      - sim.control_tick_s
      - recording.collection_every_ticks
      - robust.collect
    outs:
      - data/robust_dataset.parquet

  robust_train:
    cmd: python stages/robust_train.py params.yaml data/robust_dataset.parquet data/robust_model.npz
      reports/robust_train.json reports/robust_train_loss.csv
    deps:
      - data/params_checked.txt
      - stages/robust_train.py
      - quad/config
      - quad/__init__.py
      - quad/columns.py
      - quad/control/conditioning.py
      - quad/control/layout.py
      - quad/control/srbd.py
      - quad/float_paths.py
      - quad/robot
      - ${robot.files_dir}         # the robot's MJCF and all it reads (params.yaml)
      - quad/sim/disturbance.py
      - quad/sim/disturbance_draw.py
      - quad/sources.py
      - quad/stage.py
      - quad/store/io.py
      - quad/study/robust_train.py
      - quad/study/train.py
      - quad/surrogate/ensemble.py
      - quad/surrogate/fitting.py
      - quad/surrogate/model_file.py
      - quad/surrogate/network.py
      - quad/surrogate/robust_model.py
      - data/robust_dataset.parquet
    params:
      - robot
      - train.hidden_layers
      - train.hidden_units
      - train.learning_rate
      - train.weight_decay
      - train.batch_size
      - train.max_epochs
      - train.patience
      - train.seed
      - train.threads
      - robust.train
    outs:
      - data/robust_model.npz
    metrics:
      - reports/robust_train.json:
          cache: false
    plots:
      - reports/robust_train_loss.csv:
          cache: false

  robust_tune:
    cmd: python stages/robust_tune.py params.yaml data/robust_model.npz data/robust_q.parquet
      reports/robust_tune.json
    deps:
      - data/params_checked.txt
      - stages/robust_tune.py
      - quad/config
      - quad/__init__.py
      - quad/columns.py
      - quad/control/conditioning.py
      - quad/control/layout.py
      - quad/control/srbd.py
      - quad/float_paths.py
      - quad/robot
      - ${robot.files_dir}         # the robot's MJCF and all it reads (params.yaml)
      - quad/sim/disturbance.py
      - quad/sim/disturbance_draw.py
      - quad/sources.py
      - quad/stage.py
      - quad/store/io.py
      - quad/study/grid.py
      - quad/study/optimise.py
      - quad/study/robust_tune.py
      - quad/surrogate/ensemble.py
      - quad/surrogate/model_file.py
      - quad/surrogate/network.py
      - quad/surrogate/robust_model.py
      - data/robust_model.npz
    params:
      - robot
      - mpc.q_sets.manual
      - grid
      - optimise.q_range
      - optimise.smoothness_weight
      - robust.disturbances
      - robust.tune
    outs:
      - data/robust_q.parquet
    metrics:
      - reports/robust_tune.json:
          cache: false

  robust_refine:
    cmd: >-
      python stages/robust_refine.py params.yaml data/robust_dataset.parquet data/robust_model.npz
      data/robust_q.parquet data/robust_refined data/robust_refined_q.parquet data/robust_refined_model.npz
      reports/robust_refine.json
    deps:
      - data/params_checked.txt
      - stages/robust_refine.py
      - quad/config
      - quad/control
      - quad/robot
      - ${robot.files_dir}         # the robot's MJCF and all it reads (params.yaml)
      - quad/sim
      - quad/estimation
      - quad/recording/mcap_log.py
      - quad/recording/robot_meta.py
      - quad/recording/schema.py
      - quad/__init__.py
      - quad/columns.py
      - quad/float_paths.py
      - quad/methods/robust_refine.py
      - quad/metrics.py
      - quad/parallel.py
      - quad/sampling.py
      - quad/sources.py
      - quad/stage.py
      - quad/store/io.py
      - quad/store/lock.py
      - quad/store/rollout_jobs.py
      - quad/store/shards.py
      - quad/study/dataset.py
      - quad/study/grid.py
      - quad/study/optimise.py
      - quad/study/robust_train.py
      - quad/study/robust_tune.py
      - quad/study/train.py
      - quad/surrogate/ensemble.py
      - quad/surrogate/fitting.py
      - quad/surrogate/model_file.py
      - quad/surrogate/network.py
      - quad/surrogate/robust_model.py
      - data/robust_dataset.parquet
      - data/robust_model.npz
      - data/robust_q.parquet
    params:
      - robot
      - sim
      - estimation
      - sensors
      - latency
      - control
      - gait
      - swing
      - stance
      - mpc
      - recording.collection_every_ticks
      - collect
      - train
      - grid
      - optimise.q_range
      - optimise.smoothness_weight
      - mpc.q_sets.manual
      - robust.disturbances
      - robust.collect
      - robust.train
      - robust.tune
      - robust.refine
    outs:
      - data/robust_refined
      - data/robust_refined_q.parquet
      - data/robust_refined_model.npz
    metrics:
      - reports/robust_refine.json:
          cache: false

  robust_baselines:
    cmd: python stages/robust_baselines.py params.yaml data/robust_q.parquet data/robust_baselines
    deps:
      - data/params_checked.txt
      - stages/robust_baselines.py
      - quad/config
      - quad/control
      - quad/robot
      - ${robot.files_dir}         # the robot's MJCF and all it reads (params.yaml)
      - quad/sim
      - quad/estimation
      - quad/recording/mcap_log.py
      - quad/recording/robot_meta.py
      - quad/recording/schema.py
      - quad/__init__.py
      - quad/columns.py
      - quad/compare/paired_runs.py
      - quad/compare/stats.py
      - quad/float_paths.py
      - quad/methods/baselines.py
      - quad/methods/robust_baselines.py
      - quad/methods/tuners.py
      - quad/metrics.py
      - quad/parallel.py
      - quad/sampling.py
      - quad/sources.py
      - quad/stage.py
      - quad/store/io.py
      - quad/store/lock.py
      - quad/store/load_q_table.py
      - quad/store/q_table.py
      - quad/store/rollout_jobs.py
      - quad/store/shards.py
      - quad/study/dataset.py
      - quad/study/validate.py
      - data/robust_q.parquet
    params:
      - robot
      - sim
      - estimation
      - sensors
      - latency
      - control
      - gait
      - swing
      - stance
      - mpc
      - recording.collection_every_ticks
      - baselines
      - robust.disturbances
      - robust.collect.duration_s
      - robust.tune.fall_cost
      - robust.baselines
      - robust.validate.initial_joint_noise_rad
    outs:
      - data/robust_baselines

  robust_offset:
    cmd: python stages/robust_offset.py params.yaml data/robust_q.parquet data/robust_offset_q.parquet
      reports/robust_offset.json
    deps:
      - data/params_checked.txt
      - stages/robust_offset.py
      - quad/config
      - quad/control
      - quad/robot
      - ${robot.files_dir}         # the robot's MJCF and all it reads (params.yaml)
      - quad/sim
      - quad/estimation
      - quad/recording/mcap_log.py
      - quad/recording/robot_meta.py
      - quad/recording/schema.py
      - quad/__init__.py
      - quad/columns.py
      - quad/compare/paired_runs.py
      - quad/compare/stats.py
      - quad/methods/robust_conditions.py
      - quad/metrics.py
      - quad/parallel.py
      - quad/sampling.py
      - quad/store/rollout_jobs.py
      - quad/float_paths.py
      - quad/sources.py
      - quad/stage.py
      - quad/store/io.py
      - quad/store/load_q_table.py
      - quad/store/lock.py
      - quad/store/q_table.py
      - quad/study/journal.py
      - quad/study/robust_offset.py
      - data/robust_q.parquet
    params:
      - robot
      - sim
      - estimation
      - sensors
      - latency
      - control
      - gait
      - swing
      - stance
      - mpc
      - robust.disturbances
      - robust.tune.penalty_weight
      - robust.tune.height_margin
      - robust.validate
      - robust.offset
    outs:
      - data/robust_offset_q.parquet
    metrics:
      - reports/robust_offset.json:
          cache: false

  robust_validate:
    cmd: >-
      python stages/robust_validate.py params.yaml data/robust_q.parquet data/robust_refined_q.parquet
      data/robust_offset_q.parquet data/optimised_q.parquet
      data/refined_q.parquet - data/robust_baselines/tuned_q.parquet
      data/robust_validate reports/robust_validate.md reports/robust_validate.json
    deps:
      - data/params_checked.txt
      - stages/robust_validate.py
      - quad/config
      - quad/control
      - quad/robot
      - ${robot.files_dir}         # the robot's MJCF and all it reads (params.yaml)
      - quad/sim
      - quad/estimation
      - quad/recording/mcap_log.py
      - quad/recording/robot_meta.py
      - quad/recording/schema.py
      - quad/__init__.py
      - quad/columns.py
      - quad/compare/paired_runs.py
      - quad/compare/stats.py
      - quad/float_paths.py
      - quad/methods/baselines.py
      - quad/methods/robust_baselines.py
      - quad/methods/tuners.py
      - quad/metrics.py
      - quad/parallel.py
      - quad/sampling.py
      - quad/sources.py
      - quad/stage.py
      - quad/store/io.py
      - quad/store/lock.py
      - quad/store/load_q_table.py
      - quad/store/q_table.py
      - quad/store/rollout_jobs.py
      - quad/store/shards.py
      - quad/study/dataset.py
      - quad/study/validate.py
      - quad/methods/robust_conditions.py
      - quad/methods/robust_validate.py
      - quad/methods/robustness.py
      - quad/methods/schedules.py
      - data/robust_q.parquet
      - data/robust_refined_q.parquet
      - data/robust_offset_q.parquet
      - data/optimised_q.parquet
      - data/refined_q.parquet
      - data/robust_baselines/tuned_q.parquet
    params:
      - robot
      - sim
      - estimation
      - sensors
      - latency
      - control
      - gait
      - swing
      - stance
      - mpc
      - baselines.tuners
      - baselines.nodes_vx_mps
      - baselines.nodes_vy_mps
      - baselines.bo_nodes
      - recording.collection_every_ticks
      - robust.disturbances
      - robust.collect.duration_s
      - robust.tune.fall_cost
      - robust.validate
    outs:
      - data/robust_validate
      - reports/robust_validate.md:
          cache: false
    metrics:
      - reports/robust_validate.json:
          cache: false

  adaptive_tune:
    cmd: python stages/adaptive_tune.py params.yaml data/robust_offset_q.parquet data/robust_model.npz
      data/adaptive_q.parquet reports/adaptive_tune.json
    deps:
      - data/params_checked.txt
      - stages/adaptive_tune.py
      - quad/config
      - quad/control
      - quad/robot
      - ${robot.files_dir}         # the robot's MJCF and all it reads (params.yaml)
      - quad/sim
      - quad/estimation
      - quad/recording/mcap_log.py
      - quad/recording/robot_meta.py
      - quad/recording/schema.py
      - quad/__init__.py
      - quad/columns.py
      - quad/compare/paired_runs.py
      - quad/compare/stats.py
      - quad/metrics.py
      - quad/parallel.py
      - quad/sampling.py
      - quad/store/lock.py
      - quad/store/rollout_jobs.py
      - quad/study/adaptive_offsets.py
      - quad/study/journal.py
      - quad/float_paths.py
      - quad/sources.py
      - quad/stage.py
      - quad/store/io.py
      - quad/store/load_q_table.py
      - quad/store/q_table.py
      - quad/study/adaptive_tune.py
      - quad/study/grid.py
      - quad/study/optimise.py
      - quad/study/robust_tune.py
      - quad/surrogate/ensemble.py
      - quad/surrogate/model_file.py
      - quad/surrogate/network.py
      - quad/surrogate/robust_model.py
      - data/robust_model.npz
      - data/robust_offset_q.parquet
    params:
      - robot
      - sim
      - estimation
      - sensors
      - latency
      - control
      - gait
      - swing
      - stance
      - mpc
      - grid
      - optimise.q_range
      - optimise.smoothness_weight
      - robust.disturbances
      - robust.tune
      - adaptive.tune
      - adaptive.validate.duration_s
      - adaptive.validate.initial_joint_noise_rad
    outs:
      - data/adaptive_q.parquet
    metrics:
      - reports/adaptive_tune.json:
          cache: false

  adaptive_validate:
    cmd: >-
      python stages/adaptive_validate.py params.yaml data/robust_offset_q.parquet data/robust_refined_q.parquet
      data/adaptive_q.parquet data/adaptive_validate reports/adaptive_validate.md reports/adaptive_validate.json
    deps:
      - data/params_checked.txt
      - stages/adaptive_validate.py
      - quad/config
      - quad/control
      - quad/robot
      - ${robot.files_dir}         # the robot's MJCF and all it reads (params.yaml)
      - quad/sim
      - quad/estimation
      - quad/recording/mcap_log.py
      - quad/recording/schema.py
      - quad/__init__.py
      - quad/columns.py
      - quad/compare/paired_runs.py
      - quad/compare/stats.py
      - quad/float_paths.py
      - quad/methods/adaptive_validate.py
      - quad/methods/robustness.py
      - quad/metrics.py
      - quad/parallel.py
      - quad/sampling.py
      - quad/sources.py
      - quad/stage.py
      - quad/store/io.py
      - quad/store/load_q_table.py
      - quad/store/lock.py
      - quad/store/q_table.py
      - data/robust_offset_q.parquet
      - data/robust_refined_q.parquet
      - data/adaptive_q.parquet
    params:
      - robot
      - sim
      - estimation
      - sensors
      - latency
      - control
      - gait
      - swing
      - stance
      - mpc
      - robust.disturbances.payload
      - adaptive.validate
    outs:
      - data/adaptive_validate
      - reports/adaptive_validate.md:
          cache: false
    metrics:
      - reports/adaptive_validate.json:
          cache: false

  sensed_validate:
    cmd: >-
      python stages/sensed_validate.py params.yaml data/robust_offset_q.parquet data/adaptive_q.parquet
      data/sensed_validate reports/sensed_validate.md reports/sensed_validate.json reports/sensed_latency.csv
    deps:
      - data/params_checked.txt
      - stages/sensed_validate.py
      - quad/config
      - quad/control
      - quad/robot
      - ${robot.files_dir}         # the robot's MJCF and all it reads (params.yaml)
      - quad/sim
      - quad/estimation
      - quad/recording/mcap_log.py
      - quad/recording/robot_meta.py
      - quad/recording/schema.py
      - quad/__init__.py
      - quad/columns.py
      - quad/compare/paired_runs.py
      - quad/compare/stats.py
      - quad/float_paths.py
      - quad/methods/baselines.py
      - quad/methods/robust_baselines.py
      - quad/methods/tuners.py
      - quad/metrics.py
      - quad/parallel.py
      - quad/sampling.py
      - quad/sources.py
      - quad/stage.py
      - quad/store/io.py
      - quad/store/lock.py
      - quad/store/load_q_table.py
      - quad/store/q_table.py
      - quad/store/rollout_jobs.py
      - quad/store/shards.py
      - quad/study/dataset.py
      - quad/study/validate.py
      - quad/methods/robust_conditions.py
      - quad/methods/robust_validate.py
      - quad/methods/robustness.py
      - quad/methods/schedules.py
      - quad/methods/sensed_validate.py
      - data/robust_offset_q.parquet
      - data/adaptive_q.parquet
    params:
      - robot
      - sim
      - estimation
      - sensors
      - latency
      - control
      - gait
      - swing
      - stance
      - mpc
      - baselines.nodes_vx_mps
      - baselines.nodes_vy_mps
      - robust.disturbances
      - robust.validate
      - sensed.validate
    outs:
      - data/sensed_validate
      - reports/sensed_validate.md:
          cache: false
    metrics:
      - reports/sensed_validate.json:
          cache: false
    plots:
      - reports/sensed_latency.csv:
          cache: false
