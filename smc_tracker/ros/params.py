"""
Declare the schema's parameters on a node and keep the frozen Params in step.

Every parameter of :data:`smc_tracker.core.config.SCHEMAS` is declared with a
``ParameterDescriptor`` (description with unit and range, type, numeric range,
read-only flag). Values from the params file are checked before they are
declared, so an invalid or unknown entry stops the node with a message that
names the parameter, the value and the valid range. At run time an on-set
callback checks the whole new set (ranges, choices, the core dataclasses'
invariants such as 0 < P < 1) and refuses it with a reason, leaving the old
values in force; an accepted set rebuilds the frozen Params.
"""

from __future__ import annotations

from typing import Any, Callable, Generic, TypeVar

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.node import Node
from rclpy.parameter import Parameter
from smc_tracker.core.config import BUILTIN_PARAMS, check_value, ParamSpec, SCHEMAS, validate_flat

__all__ = ['StartupError', 'descriptor', 'ParameterManager']

T = TypeVar('T')

_TYPES = {
    'double': ParameterType.PARAMETER_DOUBLE,
    'int': ParameterType.PARAMETER_INTEGER,
    'bool': ParameterType.PARAMETER_BOOL,
    'string': ParameterType.PARAMETER_STRING,
    'string_array': ParameterType.PARAMETER_STRING_ARRAY,
}


class StartupError(Exception):
    """The node cannot start with its parameters; the message says why."""


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """
    Build the ParameterDescriptor of one schema entry.

    The numeric range is closed; open bounds are enforced by the on-set callback.
    """
    d = ParameterDescriptor(name=spec.name, type=_TYPES[spec.ptype],
                            description=spec.full_description(), read_only=spec.read_only)
    if spec.choices:
        d.additional_constraints = f'one of: {", ".join(spec.choices)}'
    if spec.ptype == 'double' and spec.lo is not None and spec.hi is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.lo),
                                                     to_value=float(spec.hi), step=0.0)]
    elif spec.ptype == 'int' and spec.lo is not None and spec.hi is not None:
        d.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi), step=0)]
    return d


def _plain(value: Any) -> Any:
    """Parameter value as a plain Python value (arrays as lists)."""
    if isinstance(value, (list, tuple)) or type(value).__name__ == 'array':
        return list(value)
    return value


class ParameterManager(Generic[T]):
    """
    The schema parameters of one node and the frozen object built from them.

    ``build(flat) -> T`` turns the complete flat dict into the frozen Params
    (it may raise ValueError, which refuses a set). ``on_change(value)`` is
    called after every accepted run-time set.
    """

    def __init__(self, node: Node, schema: str, build: Callable[[dict[str, Any]], T],
                 on_change: Callable[[T], None] | None = None) -> None:
        self.node = node
        self.schema = schema
        self.specs = {s.name: s for s in SCHEMAS[schema]}
        self._build = build
        self._on_change = on_change
        overrides = {name: _plain(p.value)
                     for name, p in getattr(node, '_parameter_overrides', {}).items()}
        try:
            flat = validate_flat(schema, overrides)
            value = build(flat)
        except ValueError as exc:
            msg = f'node {node.get_name()!r}: invalid parameters: {exc}'
            raise StartupError(msg) from None
        self.flat: dict[str, Any] = flat
        self.value: T = value
        self._pending: tuple[dict[str, Any], T] | None = None
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)
        self._declaring = True
        try:
            node.declare_parameters('', [(s.name, flat[s.name], descriptor(s))
                                         for s in SCHEMAS[schema]])
        except Exception as exc:  # rclpy's own checks (type, range): same message shape
            msg = f'node {node.get_name()!r}: invalid parameters: {exc}'
            raise StartupError(msg) from None
        finally:
            self._declaring = False

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        """Check a set as a whole; refuse it with a reason if any value is invalid."""
        new = dict(self.flat)
        for p in params:
            if p.name in BUILTIN_PARAMS or p.name not in self.specs:
                continue
            try:
                new[p.name] = check_value(self.specs[p.name], _plain(p.value))
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        try:
            new = validate_flat(self.schema, new)
            value = self._build(new)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._pending = (new, value)
        return SetParametersResult(successful=True)

    def _post_set(self, params: list[Parameter]) -> None:
        """Commit the set checked by :meth:`_on_set`."""
        if self._pending is None:
            return
        self.flat, self.value = self._pending
        self._pending = None
        if not self._declaring:
            names = ', '.join(f'{p.name}={_plain(p.value)!r}' for p in params)
            self.node.get_logger().info(f'parameters set: {names}')
            if self._on_change is not None:
                self._on_change(self.value)
