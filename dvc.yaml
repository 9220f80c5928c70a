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
