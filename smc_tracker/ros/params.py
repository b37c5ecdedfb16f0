"""
Declare the schema's parameters on a node and keep the frozen Params in step.

Every parameter of :data:`smc_tracker.params.schema.SCHEMAS` is declared with a
``ParameterDescriptor`` (description with unit and range, type, numeric range,
read-only flag). Values from the params file are checked before they are
declared, so an invalid or unknown entry stops the node with a message that
names the parameter, the value and the valid range. At run time an on-set
callback checks the whole new set (ranges, choices, the core dataclasses'
invariants such as 0 < P < 1) and refuses it with a reason, leaving the old
values in force; an accepted set rebuilds the frozen Params.

Parameter files under any namespace: rcl gives a node the merged values of
every section of every ``--params-file`` whose key matches the node's fully
qualified name (``/**``, ``/**/smc_controller``, ``smc_controller`` = only
``/smc_controller``, ``/robot1/*``, ...), without saying which section a value
came from. :func:`check_overrides` reads the files again (PyYAML) to tell:
an unknown name given in a section that names the node (its last component
has no ``*``) or with ``-p`` is refused (a typo must not pass); an unknown
name given only in wildcard sections (``/**``, ``/robot1/*``: a bringup file
shared by many nodes) is ignored with a debug line.
"""

from __future__ import annotations

import math
from pathlib import Path
import re
import sys
from typing import Any, Callable, Generic, Sequence, TypeVar

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.node import Node
from rclpy.parameter import Parameter
from smc_tracker.core.controllers import CONTROLLERS
from smc_tracker.params import (BUILTIN_PARAMS, check_value, controller_defaults, ParamSpec,
                                SCHEMAS, validate_flat)
from smc_tracker.params.loader import check_section_values, node_sections

__all__ = ['StartupError', 'descriptor', 'ParameterManager', 'check_overrides',
           'set_process_args', 'params_files', 'section_matches', 'is_wildcard_section',
           'override_sources']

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


_PROCESS_ARGS: list[str] | None = None


def set_process_args(args: Sequence[str] | None) -> None:
    """Remember the arguments given to ``rclpy.init`` (``None``: ``sys.argv``)."""
    global _PROCESS_ARGS
    _PROCESS_ARGS = list(args) if args is not None else None


def _process_args() -> list[str]:
    return list(_PROCESS_ARGS) if _PROCESS_ARGS is not None else list(sys.argv)


def _ros_sections(args: Sequence[str]) -> list[list[str]]:
    """Return the ``--ros-args ... [--]`` sections of a command line."""
    out: list[list[str]] = []
    cur: list[str] | None = None
    for a in args:
        if a == '--ros-args':
            cur = []
            out.append(cur)
        elif a == '--' and cur is not None:
            cur = None
        elif cur is not None:
            cur.append(a)
    return out


def params_files(args: Sequence[str]) -> list[Path]:
    """Return the ``--params-file`` paths of the ROS arguments in ``args``, in order."""
    files: list[Path] = []
    for sec in _ros_sections(args):
        for i, a in enumerate(sec[:-1]):
            if a == '--params-file':
                files.append(Path(sec[i + 1]))
    return files


def _cli_param_names(args: Sequence[str], node_fqn: str) -> set[str]:
    """Names set with ``-p name:=v`` or ``-p node:name:=v`` (for this node) in ``args``."""
    names: set[str] = set()
    node_name = node_fqn.rsplit('/', 1)[-1]
    for sec in _ros_sections(args):
        for i, a in enumerate(sec[:-1]):
            if a in ('-p', '--param') and ':=' in sec[i + 1]:
                left = sec[i + 1].split(':=', 1)[0]
                if ':' in left:
                    target, name = left.split(':', 1)
                    if target not in (node_name, node_fqn):
                        continue
                    names.add(name)
                else:
                    names.add(left)
    return names


def _section_regex(key: str) -> re.Pattern[str]:
    key = key if key.startswith('/') else '/' + key
    out = ''
    i = 0
    while i < len(key):
        if key.startswith('/**', i):
            out += '(/[^/]+)*'
            i += 3
        elif key[i] == '*':
            out += '[^/]+'
            i += 1
        else:
            out += re.escape(key[i])
            i += 1
    return re.compile(out)


def section_matches(key: str, node_fqn: str) -> bool:
    """
    Whether the params-file section ``key`` applies to the node ``node_fqn``, as rcl decides.

    A bare key gets a leading ``/`` (``smc_controller`` is ``/smc_controller``,
    so it does not match ``/robot1/smc_controller``); ``/**`` stands for any
    number of name tokens, ``*`` for one.
    """
    return _section_regex(key).fullmatch(node_fqn) is not None


def is_wildcard_section(key: str) -> bool:
    """Whether a section key leaves the node name open (``/**``, ``/robot1/*``)."""
    return '*' in key.rstrip('/').rsplit('/', 1)[-1]


def _flat(tree: Any, prefix: str = '') -> dict[str, Any]:
    out: dict[str, Any] = {}
    if isinstance(tree, dict):
        for k, v in tree.items():
            if isinstance(v, dict):
                out.update(_flat(v, f'{prefix}{k}.'))
            else:
                out[f'{prefix}{k}'] = v
    return out


def override_sources(files: Sequence[Path], node_fqn: str) -> dict[str, list[tuple[str, str]]]:
    """
    For every name the files give ``node_fqn``: the ``(file, section key)`` pairs giving it.

    A file that cannot be read or parsed is skipped (rcl has parsed it
    already, or the node would not have started).
    """
    import yaml
    out: dict[str, list[tuple[str, str]]] = {}
    for f in files:
        try:
            data = yaml.safe_load(Path(f).read_text())
        except (OSError, yaml.YAMLError):
            continue
        if not isinstance(data, dict):
            continue
        for key, block in data.items():
            if not isinstance(block, dict) or not section_matches(str(key), node_fqn):
                continue
            for name in _flat(block.get('ros__parameters')):
                out.setdefault(name, []).append((str(f), str(key)))
    return out


def check_overrides(node: Node, known: Callable[[str], bool],
                    cli_args: Sequence[str] | None = None) -> dict[str, Any]:
    """
    Return the node's parameter overrides (plain values) less the foreign wildcard ones.

    ``known(name)`` tells whether the node has the parameter. An unknown name
    raises :class:`StartupError` (naming it, its value and where it came from)
    unless every section giving it is a wildcard section and no ``-p`` sets it;
    those are dropped with one debug line. ``cli_args``: the node's own
    arguments (``Node(cli_args=...)``), read besides the process's arguments
    (:func:`set_process_args`, else ``sys.argv``).
    """
    overrides = {name: _plain(p.value)
                 for name, p in getattr(node, '_parameter_overrides', {}).items()}
    unknown = [n for n in overrides
               if not (n in BUILTIN_PARAMS or n.startswith('qos_overrides.') or known(n))]
    if not unknown:
        return overrides
    args = _process_args() + list(cli_args or [])
    fqn = node.get_fully_qualified_name()
    sources = override_sources(params_files(args), fqn)
    from_cli = _cli_param_names(args, fqn)
    ignored: list[str] = []
    for name in unknown:
        where = sources.get(name, [])
        wild = bool(where) and all(is_wildcard_section(k) for _f, k in where)
        if wild and name not in from_cli:
            ignored.append(f'{name} ({", ".join(f"{k} in {f}" for f, k in where)})')
            del overrides[name]
            continue
        origin = ('-p on the command line' if name in from_cli else
                  ', '.join(f'section {k!r} of {f}' for f, k in where if not
                            is_wildcard_section(k)) or 'a parameter override')
        msg = (f'node {fqn!r}: invalid parameters: unknown parameter {name!r} = '
               f'{overrides[name]!r} '
               f'(from {origin}); it is not a parameter of this node (a typo?). '
               f'Shared files may hold foreign keys only under wildcard sections '
               f'such as /** or /robot1/*')
        raise StartupError(msg)
    node.get_logger().debug(
        f'ignored {len(ignored)} parameters of wildcard sections that are not '
        f'parameters of this node: {"; ".join(ignored)}')
    return overrides


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """
    Build the ParameterDescriptor of one schema entry.

    A ROS range is closed: an open bound is advertised as the nearest
    accepted value (for a double the next double inside: ``k1 > 0`` as
    ``from_value = 5e-324``; for an integer the next integer), so every value
    of the advertised range is accepted, and the description says it (``> 0.0``).
    rclpy's own range check accepts values within a relative 1e-6 of a bound;
    the on-set callback refuses the bound itself.
    """
    text = spec.full_description()
    bounds = []
    if spec.lo is not None and spec.lo_open:
        bounds.append(f'> {spec.lo}')
    if spec.hi is not None and spec.hi_open:
        bounds.append(f'< {spec.hi}')
    if bounds and spec.ptype in ('double', 'int'):
        text += f' ({" and ".join(bounds)})'
    d = ParameterDescriptor(name=spec.name, type=_TYPES[spec.ptype],
                            description=text, read_only=spec.read_only)
    if spec.choices:
        d.additional_constraints = f'one of: {", ".join(spec.choices)}'
    if spec.ptype == 'double' and spec.lo is not None and spec.hi is not None:
        lo, hi = float(spec.lo), float(spec.hi)
        d.floating_point_range = [FloatingPointRange(
            from_value=math.nextafter(lo, math.inf) if spec.lo_open else lo,
            to_value=math.nextafter(hi, -math.inf) if spec.hi_open else hi, step=0.0)]
    elif spec.ptype == 'int' and spec.lo is not None and spec.hi is not None:
        d.integer_range = [IntegerRange(from_value=int(spec.lo) + int(spec.lo_open),
                                        to_value=int(spec.hi) - int(spec.hi_open), step=0)]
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
    called after every accepted run-time set. Unknown names in the overrides:
    :func:`check_overrides` (``cli_args``: the node's own ``Node(cli_args=)``).
    """

    def __init__(self, node: Node, schema: str, build: Callable[[dict[str, Any]], T],
                 on_change: Callable[[T], None] | None = None,
                 cli_args: Sequence[str] | None = None) -> None:
        self.node = node
        self.schema = schema
        self.specs = {s.name: s for s in SCHEMAS[schema]}
        self._build = build
        self._on_change = on_change
        overrides = check_overrides(node, self.specs.__contains__, cli_args)
        try:
            # a later --params-file's value of another type: rcl drops it without a word
            fqn = node.get_fully_qualified_name()
            check_section_values(schema, node_sections(
                params_files(_process_args() + list(cli_args or [])),
                lambda key: section_matches(key, fqn)), overrides)
            flat = validate_flat(schema, overrides)
            value = build(flat)
        except ValueError as exc:
            msg = f'node {node.get_name()!r}: invalid parameters: {exc}'
            raise StartupError(msg) from None
        self.flat: dict[str, Any] = flat
        self.value: T = value
        self._pending: tuple[dict[str, Any], T] | None = None
        # the names given explicitly (start-up overrides, then every run-time set): a
        # controller switch sets the controller's defaults of the others (controller_defaults)
        self.explicit: set[str] = {n for n in overrides if n in self.specs}
        self._derived: dict[str, Any] = {}
        node.add_pre_set_parameters_callback(self._pre_set)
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

    def _pre_set(self, params: list[Parameter]) -> list[Parameter]:
        """
        Add the controller's defaults to a set that switches ``controller``.

        The rule of the start-up (:func:`smc_tracker.params.validate_flat`):
        a controller-dependent parameter never given explicitly (at start-up
        or in an earlier set) nor in this set takes the new controller's
        default (``smc-paper``: lambda = 1), so ``ros2 param set ...
        controller smc-paper`` equals ``-p controller:=smc-paper``.
        """
        self._derived = {}
        if self.schema != 'smc_controller':
            return params
        ctrl = [p.value for p in params if p.name == 'controller']
        if not ctrl or not isinstance(ctrl[-1], str) or ctrl[-1] not in CONTROLLERS:
            return params   # no switch, or a bad name the on-set check refuses
        given = self.explicit | {p.name for p in params}
        for name, value in controller_defaults(ctrl[-1], given).items():
            if self.flat.get(name) != value:
                self._derived[name] = value
        return list(params) + [Parameter(n, value=v) for n, v in self._derived.items()]

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        """Check a set as a whole; refuse it with a reason if any value is invalid."""
        if not any(p.name in self.specs for p in params):
            # not ours (qos_overrides.* declared by an endpoint, use_sim_time): nothing to
            # check, log or pass to on_change
            self._pending = None
            return SetParametersResult(successful=True)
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
        old = self.flat
        self.flat, self.value = self._pending
        self._pending = None
        if not self._declaring:
            self.explicit |= {p.name for p in params
                              if p.name in self.specs and p.name not in self._derived}
            # one line per accepted set, naming the values that changed
            note = " (the controller's default)"
            changed = [f'{n}={self.flat[n]!r}' + (note if n in self._derived else '')
                       for n in dict.fromkeys(p.name for p in params)
                       if n in self.specs and old.get(n) != self.flat[n]]
            self._derived = {}
            if changed:
                self.node.get_logger().info(f'parameters set: {", ".join(changed)}')
            if self._on_change is not None:
                self._on_change(self.value)
