plots:
  - reports/train_loss.csv:
      x: epoch
      y: [train_loss, val_loss]

stages:
  controller_report:
    cmd: python stages/controller_report.py params.yaml reports/controller.md reports/controller.json
    deps:
      - stages/controller_report.py
      - quad/config.py
      - quad/control
      - quad/robot
      - quad/sim
      - quad/metrics.py
      - quad/pipeline/controller_report.py
    params:
      - robot
      - sim
      - control
      - gait
      - swing
      - stance
      - mpc
      - controller_report
    outs:
      - reports/controller.md:
          cache: false
    metrics:
      - reports/controller.json:
          cache: false

  collect:
    cmd: python stages/collect.py params.yaml data/rollouts reports/collect.json
    deps:
      - stages/collect.py
      - quad/__init__.py
      - quad/config.py
      - quad/control
      - quad/robot
      - quad/sim
      - quad/sampling.py
      - quad/recording
      - quad/parallel.py
      - quad/pipeline/collect.py
      - quad/pipeline/io.py
    params:
      - robot
      - sim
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
      - data/rollouts:
          persist: true
    metrics:
      - reports/collect.json:
          cache: false

  dataset:
    cmd: python stages/dataset.py params.yaml data/rollouts data/dataset.parquet
    deps:
      - stages/dataset.py
      - quad/config.py
      - quad/metrics.py
      - quad/parallel.py
      - quad/recording/mcap_log.py
      - quad/recording/schema.py
      - quad/pipeline/dataset.py
      - quad/pipeline/collect.py
      - quad/pipeline/stage.py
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
    cmd: python stages/train.py params.yaml data/dataset.parquet data/model.npz reports/train.json reports/train_loss.csv
    deps:
      - stages/train.py
      - quad/config.py
      - quad/pipeline/surrogate.py
      - quad/pipeline/train.py
      - quad/pipeline/stage.py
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
    outs:
      - data/model.npz
    metrics:
      - reports/train.json:
          cache: false
    plots:
      - reports/train_loss.csv:
          cache: false

  grid:
    cmd: python stages/grid.py params.yaml data/dataset.parquet data/grid.parquet reports/figures/fig1_best_composite.png
    deps:
      - stages/grid.py
      - quad/config.py
      - quad/pipeline/grid.py
      - quad/pipeline/collect.py
      - quad/pipeline/stage.py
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
    cmd: python stages/optimise.py params.yaml data/grid.parquet data/model.npz data/optimised_q.parquet reports/optimise.json
    deps:
      - stages/optimise.py
      - quad/config.py
      - quad/pipeline/optimise.py
      - quad/pipeline/surrogate.py
      - quad/pipeline/collect.py
      - quad/pipeline/stage.py
      - data/grid.parquet
      - data/model.npz
    params:
      - optimise.objective
      - optimise.initial_q_set
      - optimise.iterations
      - optimise.learning_rate
      - optimise.smoothness_weight
      - optimise.q_range
      - mpc.q_sets
      - mpc.desired_height_m
    outs:
      - data/optimised_q.parquet
    metrics:
      - reports/optimise.json:
          cache: false

  validate:
    cmd: >-
      python stages/validate.py params.yaml data/optimised_q.parquet data/model.npz data/validation
      reports/validation.md reports/validation.json reports/figures/validation
    deps:
      - stages/validate.py
      - quad/__init__.py
      - quad/config.py
      - quad/control
      - quad/robot
      - quad/sim
      - quad/metrics.py
      - quad/parallel.py
      - quad/recording
      - quad/pipeline/dataset.py
      - quad/pipeline/grid.py
      - quad/pipeline/optimise.py
      - quad/pipeline/surrogate.py
      - quad/pipeline/validate.py
      - quad/pipeline/collect.py
      - quad/pipeline/stage.py
      - data/optimised_q.parquet
      - data/model.npz
    params:
      - robot
      - sim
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
    outs:
      - data/validation
      - reports/validation.md:
          cache: false
      - reports/figures/validation:
          cache: false
    metrics:
      - reports/validation.json:
          cache: false
