"""
Parameter schema of the nodes (no rclpy here): the tables, their defaults and their check.

One table per node (``SCHEMAS``): every parameter's dotted name, ROS type,
default, description, unit and valid range, declared once
(:class:`~smc_tracker.params.spec.ParamSpec`), in one module per component:
:mod:`~smc_tracker.params.controller_schema`,
:mod:`~smc_tracker.params.robot_schema` (the simulated and the physical
robot), :mod:`~smc_tracker.params.reference_schema` and
:mod:`~smc_tracker.params.recorder_schema`. The defaults come from the core
dataclasses, so the YAML file, the nodes and the offline simulation share one
source. :func:`validate_flat` checks a node's values against its table and
the core dataclasses' own invariants (built by :mod:`smc_tracker.params.builders`).
The YAML loader of the node format is :mod:`smc_tracker.params.loader`.
"""

from __future__ import annotations

from typing import Any, Collection, Mapping

from smc_tracker.core.controllers import ControllerParams, CONTROLLERS
from smc_tracker.errors import BadConfigError, ParameterError
from smc_tracker.params.builders import (controller_params_from, disturbance_params_from,
                                         robot_params_from)
from smc_tracker.params.controller_schema import controller_specs
from smc_tracker.params.recorder_schema import RECORDED_TOPICS, recorder_specs
from smc_tracker.params.reference_schema import reference_specs
from smc_tracker.params.robot_schema import physical_node_specs, robot_node_specs
from smc_tracker.params.spec import check_value, ParamSpec

__all__ = [
    'SCHEMAS', 'NODE_NAMES', 'BUILTIN_PARAMS', 'defaults', 'validate_flat',
    'CONTROLLER_DEFAULTS', 'controller_defaults',
    # the recorder's default topics (recorder_schema's): ros/recorder_node.py and
    # cli/run.py import them from here
    'RECORDED_TOPICS',
]

# parameters every rclpy node declares itself; allowed in any block, not in the schema
BUILTIN_PARAMS = ('use_sim_time', 'start_type_description_service')

SCHEMAS: dict[str, tuple[ParamSpec, ...]] = {
    'reference_publisher': reference_specs(),
    'smc_controller': controller_specs(),
    'sim_robot': robot_node_specs(),
    'bag_recorder': recorder_specs(),
    'physical_robot': physical_node_specs(),
}
NODE_NAMES = tuple(SCHEMAS)


def _spec_map(node: str) -> dict[str, ParamSpec]:
    if node not in SCHEMAS:
        msg = f'node must be one of {", ".join(SCHEMAS)}, got {node!r}'
        raise BadConfigError(msg)
    return {s.name: s for s in SCHEMAS[node]}


def defaults(node: str) -> dict[str, Any]:
    """Flat ``{name: default}`` of a node's schema."""
    return {s.name: (list(s.default) if isinstance(s.default, list) else s.default)
            for s in SCHEMAS[node]}


# Defaults that depend on the controller: ``smc-paper`` is the paper's literal law with the
# paper's gains, and the paper's surfaces (15)/(16) have lambda = 1 (docs/paper.md); the
# regularised ``smc`` keeps ControllerParams' own (lambda = 2). A value given explicitly wins.
CONTROLLER_DEFAULTS: dict[str, dict[str, float]] = {
    'smc-paper': {'lambda1': 1.0, 'lambda2': 1.0},
}


def controller_defaults(controller: str, explicit: Collection[str] = ()) -> dict[str, float]:
    """
    Defaults of every controller-dependent parameter for ``controller``, less ``explicit`` ones.

    A name any controller sets (:data:`CONTROLLER_DEFAULTS`) gets that
    controller's value, else the ControllerParams default: switching from
    ``smc-paper`` back to ``smc`` restores lambda = 2 unless it was given.
    """
    if controller not in CONTROLLERS:
        msg = f'controller must be one of {", ".join(CONTROLLERS)}; got {controller!r}'
        raise BadConfigError(msg)
    base = ControllerParams()
    names = sorted({k for d in CONTROLLER_DEFAULTS.values() for k in d})
    own = CONTROLLER_DEFAULTS.get(controller, {})
    return {k: float(own.get(k, getattr(base, k))) for k in names if k not in explicit}


def validate_flat(node: str, values: Mapping[str, Any]) -> dict[str, Any]:
    """
    Merge ``values`` over the node's defaults and check every one.

    Unknown names are an error (rclpy built-ins such as ``use_sim_time`` are
    allowed and dropped). For ``smc_controller``, the defaults of the chosen
    controller (:data:`CONTROLLER_DEFAULTS`) replace the schema defaults of the
    names that ``values`` does not give. Returns the complete flat dict.
    """
    specs = _spec_map(node)
    out = defaults(node)
    ctrl = values.get('controller', out.get('controller'))
    if node == 'smc_controller' and ctrl in CONTROLLERS:   # a bad name is refused below
        out.update(controller_defaults(str(ctrl), values))
    for name, val in values.items():
        if name in BUILTIN_PARAMS or name.startswith('qos_overrides.'):
            continue
        if name not in specs:
            msg = f'unknown parameter {name!r} for node {node!r}'
            raise ParameterError(msg, name)
        try:
            out[name] = check_value(specs[name], val)
        except BadConfigError as exc:
            raise ParameterError(str(exc), name) from None
    _cross_check(node, out)
    return out


def _cross_check(node: str, flat: Mapping[str, Any]) -> None:
    """Check what involves the core dataclasses (their own invariants)."""
    if node == 'smc_controller':
        controller_params_from(flat)
    elif node == 'sim_robot':
        robot_params_from(flat)
        disturbance_params_from(flat)
    elif node == 'physical_robot':
        from smc_tracker.physical.loop import check_timing, physical_params_from, PhysicalConfig
        check_timing(physical_params_from(flat), PhysicalConfig.from_flat(flat))
