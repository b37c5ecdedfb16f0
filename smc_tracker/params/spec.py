"""
One parameter's declaration (:class:`ParamSpec`) and the check of a value against it.

A :class:`ParamSpec` holds a parameter's dotted name, strict ROS type,
default, description, unit and valid range; :func:`check_value` refuses a
value that does not fit it with a :class:`~smc_tracker.errors.BadConfigError`
naming the parameter, the value and the valid range. The types are the
strict ROS ones: a ``double`` parameter must be written with a decimal point
(``5.0``), as rclpy refuses an integer for a double parameter. The tables of
the nodes built from it are :mod:`smc_tracker.params.schema`'s.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

from smc_tracker.errors import BadConfigError

__all__ = ['ParamSpec', 'check_value', 'JOINTS', 'NODE_DT', 'NODE_DT_RANGE']

JOINTS = ('right', 'left')
# the default control period of every node, also its timer and odometry period [s]
# (the offline simulation's default is the core's, ControllerParams.dt)
NODE_DT = 0.01
# the control period of a node (also a timer period): inside the core's PARAM_RANGES['dt']
NODE_DT_RANGE = (1e-4, 1.0, False, False)


@dataclass(frozen=True)
class ParamSpec:
    """
    One parameter: ROS type, default, description, unit and valid range.

    ``ptype`` is one of ``double``, ``int``, ``bool``, ``string``,
    ``string_array``. ``lo``/``hi`` bound numbers (``lo_open``/``hi_open``
    exclude the bound); ``choices`` lists the values of a string (or of each
    element of a string array). ``read_only`` parameters are fixed at start-up.
    """

    name: str
    ptype: str
    default: Any
    description: str
    unit: str = ''
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] = ()
    read_only: bool = False

    def range_text(self) -> str:
        """Human-readable valid range, e.g. ``(0.0, 1.0)`` or ``one of sign, power``."""
        if self.choices:
            return 'one of ' + ', '.join(self.choices)
        if self.lo is None and self.hi is None:
            return 'any'
        lb = '(' if self.lo_open else '['
        rb = ')' if self.hi_open else ']'
        return f'{lb}{self.lo}, {self.hi}{rb}'

    def full_description(self) -> str:
        """Return the description with unit and range (the ROS ParameterDescriptor text)."""
        unit = f' [{self.unit}]' if self.unit else ''
        return f'{self.description}{unit}; valid: {self.range_text()}'


def _type_name(val: Any) -> str:
    return type(val).__name__


def check_value(spec: ParamSpec, val: Any) -> Any:
    """Check one value against its spec; returns it (lists as lists), else BadConfigError."""
    where = f'parameter {spec.name!r}'
    if spec.ptype == 'double':
        if isinstance(val, bool) or not isinstance(val, float):
            hint = ' (write it with a decimal point, e.g. 5.0)' if isinstance(val, int) else ''
            msg = (f'{where} must be a double{hint}, got {_type_name(val)} {val!r}; '
                   f'valid: {spec.range_text()}')
            raise BadConfigError(msg)
        if not math.isfinite(val):
            msg = f'{where} must be finite, got {val!r}; valid: {spec.range_text()}'
            raise BadConfigError(msg)
    elif spec.ptype == 'int':
        if isinstance(val, bool) or not isinstance(val, int):
            msg = f'{where} must be an integer, got {_type_name(val)} {val!r}'
            raise BadConfigError(msg)
    elif spec.ptype == 'bool':
        if not isinstance(val, bool):
            msg = f'{where} must be true or false, got {_type_name(val)} {val!r}'
            raise BadConfigError(msg)
    elif spec.ptype == 'string':
        if not isinstance(val, str):
            msg = f'{where} must be a string, got {_type_name(val)} {val!r}'
            raise BadConfigError(msg)
    elif spec.ptype == 'string_array':
        if not isinstance(val, (list, tuple)) or not all(isinstance(v, str) for v in val):
            msg = f'{where} must be a list of strings, got {val!r}'
            raise BadConfigError(msg)
        val = list(val)
    if spec.ptype in ('double', 'int') and (spec.lo is not None or spec.hi is not None):
        lo = -math.inf if spec.lo is None else spec.lo
        hi = math.inf if spec.hi is None else spec.hi
        if (val < lo or val > hi or (spec.lo_open and val == lo)
                or (spec.hi_open and val == hi)):
            msg = f'{where} = {val!r} is out of range; valid: {spec.range_text()}'
            raise BadConfigError(msg)
    if spec.choices:
        items = val if spec.ptype == 'string_array' else [val]
        for item in items:
            if item not in spec.choices:
                msg = f'{where} = {val!r} is not valid; valid: {spec.range_text()}'
                raise BadConfigError(msg)
    if spec.name == 'joint_order' and sorted(val) != sorted(JOINTS):
        msg = f'{where} = {val!r} must name right and left once each'
        raise BadConfigError(msg)
    return val
