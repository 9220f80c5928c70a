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
