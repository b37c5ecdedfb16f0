"""
The nodes' parameters: the schema and the loader of the node-format YAML file (no rclpy).

The ROS deployment configuration (node names, per-node parameter lists,
``use_sim_time``, ``qos_overrides``, frame ids) lives here, outside the pure
core: :mod:`smc_tracker.params.schema` declares every parameter once (type,
unit, range, description, default) and builds the core's frozen dataclasses
from a node's values; :mod:`smc_tracker.params.loader` reads
``config/smc_tracker.yaml``.
"""

from smc_tracker.params.loader import Config, flatten, load_config
from smc_tracker.params.schema import (BUILTIN_PARAMS, check_value, CONTROLLER_DEFAULTS,
                                       controller_defaults, controller_params_from, defaults,
                                       disturbance_params_from, NODE_NAMES, ParameterError,
                                       ParamSpec, robot_params_from, SCHEMAS, TRAJECTORIES,
                                       trajectory_from, validate_flat)

__all__ = [
    'ParamSpec', 'ParameterError', 'SCHEMAS', 'NODE_NAMES', 'TRAJECTORIES', 'BUILTIN_PARAMS',
    'Config',
    'defaults', 'validate_flat', 'check_value', 'controller_params_from', 'robot_params_from',
    'disturbance_params_from', 'trajectory_from', 'flatten', 'load_config',
    'CONTROLLER_DEFAULTS', 'controller_defaults',
]
