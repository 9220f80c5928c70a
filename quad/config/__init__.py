"""Typed configuration tree mirroring params.yaml, validated once at load.

Every leaf is declared with :func:`param`, which records its unit and bounds. params.yaml is the
single source of the values: the dataclasses hold no defaults, so a file that omits a field is
rejected rather than silently completed.

- ``fields``: ConfigError, :func:`param`, the state and leg names;
- ``controller``: the sections that define a rollout (robot, sim, control, gait, swing, stance, mpc,
  recording): what the collect stage depends on;
- ``study``: the stage sections (controller_report, collect, dataset, train, grid, optimise, validate);
- ``tree``: :class:`Params` and the checks across sections; ``load``: YAML -> Params;
- ``yaml_strict``: the YAML reader (no aliases, no duplicate keys, bounded size and depth, text only).
"""

from quad.config.controller import (
    ControlConfig,
    DaqpConfig,
    GaitConfig,
    MpcConfig,
    OsqpConfig,
    RecordingConfig,
    RobotConfig,
    SimConfig,
    StanceConfig,
    SwingConfig,
    WbicConfig,
)
from quad.config.fields import LEG_NAMES, STATE_NAMES, ConfigError, param
from quad.config.load import load_params, params_from_dict, q_from_set
from quad.config.study import (
    CollectConfig,
    ControllerReportConfig,
    DatasetConfig,
    GridConfig,
    OptimiseConfig,
    RefineConfig,
    TrainConfig,
    ValidateConfig,
)
from quad.config.tree import Params

__all__ = [
    "LEG_NAMES", "STATE_NAMES", "CollectConfig", "ConfigError", "ControlConfig", "ControllerReportConfig",
    "DaqpConfig", "DatasetConfig", "GaitConfig", "GridConfig", "MpcConfig", "OptimiseConfig", "OsqpConfig", "Params",
    "RecordingConfig", "RefineConfig", "RobotConfig", "SimConfig", "StanceConfig", "SwingConfig", "TrainConfig",
    "ValidateConfig",
    "WbicConfig", "load_params", "param", "params_from_dict", "q_from_set",
]
