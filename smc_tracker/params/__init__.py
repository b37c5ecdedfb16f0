"""
The nodes' parameters: the schema and the loader of the node-format YAML file (no rclpy).

The ROS deployment configuration (node names, per-node parameter lists,
``use_sim_time``, ``qos_overrides``, frame ids) lives here, outside the pure
core: :mod:`smc_tracker.params.schema` holds every node's table of
parameters (type, unit, range, description, default; declared once, by
:mod:`smc_tracker.params.spec`, one module per component) and checks a node's
values; :mod:`smc_tracker.params.builders` builds the core's frozen
dataclasses from them; :mod:`smc_tracker.params.loader` reads
``config/smc_tracker.yaml``; :mod:`smc_tracker.params.inputs` turns what a
user types (a parameter file named by an option, a pose, a named reference)
into those objects, each error naming the option. The names below are the
package's public API.
"""

from smc_tracker.params.builders import (controller_params_from, disturbance_params_from,
                                         robot_params_from, trajectory_from)
from smc_tracker.params.loader import Config, flatten, load_config
from smc_tracker.params.reference_schema import TRAJECTORIES
from smc_tracker.params.schema import (BUILTIN_PARAMS, CONTROLLER_DEFAULTS, controller_defaults,
                                       defaults, NODE_NAMES, SCHEMAS, validate_flat)
from smc_tracker.params.spec import check_value, ParamSpec

__all__ = [
    'ParamSpec', 'SCHEMAS', 'NODE_NAMES', 'TRAJECTORIES', 'BUILTIN_PARAMS',
    'Config',
    'defaults', 'validate_flat', 'check_value', 'controller_params_from', 'robot_params_from',
    'disturbance_params_from', 'trajectory_from', 'flatten', 'load_config',
    'CONTROLLER_DEFAULTS', 'controller_defaults',
]
