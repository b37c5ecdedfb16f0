"""
Read a parameter file of the node format (``config/smc_tracker.yaml``) into a :class:`Config`.

The file holds a ``ros__parameters`` block per node; the same file is given
to the nodes with ``--ros-args --params-file`` and to :func:`load_config` for
the offline tools. Every value is checked against the schema
(:mod:`smc_tracker.params.schema`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
import re
from typing import Any, Callable, Iterable, Mapping, Sequence

from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.model import RobotParams
from smc_tracker.core.references import Trajectory
from smc_tracker.errors import BadConfigError, ParameterError
from smc_tracker.params.builders import (controller_params_from, disturbance_params_from,
                                         robot_params_from, trajectory_from)
from smc_tracker.params.schema import BUILTIN_PARAMS, NODE_NAMES, SCHEMAS, validate_flat
from smc_tracker.params.spec import check_value
import yaml

__all__ = ['Config', 'flatten', 'load_config', 'node_sections', 'check_section_values']


@dataclass(frozen=True)
class Config:
    """Everything a run needs, read from one YAML file (see :func:`load_config`)."""

    controller: ControllerParams
    disturbance: DisturbanceParams
    robot: RobotParams
    trajectory: Trajectory
    trajectory_name: str
    duration: float                               # [s] run length after the start
    dt: float                                     # [s] control period
    initial_pose: tuple[float, float, float]      # [m, m, rad]
    initial_velocity: tuple[float, float]         # [m/s, rad/s]
    output_mode: str                              # torque | cmd_vel
    cmd_vel_type: str                             # stamped | unstamped
    input_mode: str                               # torque | velocity (robot)
    lockstep: bool
    robot_dt: float                               # [s] integration step of sim_robot
    reference_dt: float                           # [s] publication period of the reference
    path: str = ''                                # the YAML file
    params: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)  # flat per node
    recorder: Mapping[str, Any] = field(default_factory=dict)  # bag_recorder's given values
    explicit: Mapping[str, tuple[str, ...]] = field(default_factory=dict)  # names the file gave


def flatten(tree: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Nested ``{a: {b: 1}}`` -> ``{'a.b': 1}`` (as ROS reads a params file)."""
    out: dict[str, Any] = {}
    for k, v in tree.items():
        name = f'{prefix}{k}'
        if isinstance(v, Mapping):
            out.update(flatten(v, name + '.'))
        else:
            out[name] = v
    return out


class _RclLoader(yaml.SafeLoader):
    """
    SafeLoader that reads numbers as rcl's parameter parser does (strtod).

    YAML 1.1 (PyYAML) takes ``1e-3`` for a string; rcl reads it as a double.
    """


_RclLoader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?(?:\d+\.\d*|\.\d+|\d+)[eE][-+]?\d+$'), list('-+0123456789.'))


def node_sections(files: Sequence[Path], matches: Callable[[str], bool]
                  ) -> list[tuple[str, str, dict[str, Any]]]:
    """
    Return ``(file, section key, flat values)`` of every section whose key ``matches``.

    In the order rcl merges them (files in order, sections in file order). A
    file that cannot be read or parsed is skipped (rcl has parsed it already,
    or the node would not have started).
    """
    out: list[tuple[str, str, dict[str, Any]]] = []
    for f in files:
        try:
            data = yaml.load(Path(f).read_text(), Loader=_RclLoader)
        except (OSError, yaml.YAMLError):
            continue
        if not isinstance(data, dict):
            continue
        for key, block in data.items():
            if not isinstance(block, dict) or not matches(str(key)):
                continue
            params = block.get('ros__parameters')
            if isinstance(params, Mapping):
                out.append((str(f), str(key), flatten(params)))
    return out


def check_section_values(schema: str, sections: Iterable[tuple[str, str, Mapping[str, Any]]],
                         merged: Mapping[str, Any]) -> None:
    """
    Check every value the sections give a parameter of ``schema`` against the schema.

    rcl merges the ``--params-file`` files silently keeping an earlier value
    when a later file gives another type (a string, ``"true"``, a list for a
    double): the later value would be lost without a word. A value that does
    not pass :func:`~smc_tracker.params.spec.check_value` and is not the
    value rcl kept (``merged``; that one the node's own check refuses with the
    same message) raises BadConfigError naming the parameter, the value, the
    section and the file, as the first file's value would.
    """
    specs = {s.name: s for s in SCHEMAS[schema]}
    for fname, key, values in sections:
        for name, val in values.items():
            spec = specs.get(name)
            if spec is None:
                continue
            try:
                check_value(spec, val)
            except ValueError as exc:
                kept = merged.get(name)
                if name in merged and type(kept) is type(val) and kept == val:
                    continue
                msg = f'{exc} (from section {key!r} of {fname})'
                raise BadConfigError(msg) from None


def _key_lines(node: yaml.Node, path: Path, prefix: str = '') -> dict[str, int]:
    """Flat key -> 1-based line of a composed YAML mapping; a repeated key is an error."""
    out: dict[str, int] = {}
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            name = f'{prefix}{k.value}'
            if name in out:
                msg = (f'{path}:{k.start_mark.line + 1}: duplicate key {k.value!r} '
                       f'(first on line {out[name]})')
                raise BadConfigError(msg)
            out[name] = k.start_mark.line + 1
            out.update(_key_lines(v, path, name + '.'))
    return out


def load_config(path: str | Path) -> Config:
    """
    Read ``config/smc_tracker.yaml`` (a ``ros__parameters`` block per node) into a Config.

    Section keys as the nodes read them: ``/**/NAME``, ``NAME`` or ``/NS/NAME``
    (one section per node; the namespace is not checked offline), and
    wildcard sections (``/**``, ``/NS/*``) whose names apply to every node
    that has them (other names in them are ignored; a node's own section wins).

    Errors (malformed YAML, an unknown node or parameter, a value of the wrong
    type or out of range) raise BadConfigError (a ValueError) naming the file and the line.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        msg = f'config file {str(path)!r} cannot be read: {exc.strerror}'
        raise BadConfigError(msg) from exc
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None) or getattr(exc, 'context_mark', None)
        line = f':{mark.line + 1}' if mark is not None else ''
        problem = getattr(exc, 'problem', None) or str(exc)
        msg = f'{path}{line}: malformed YAML: {problem}'
        raise BadConfigError(msg) from None
    lines = _key_lines(root, path) if root is not None else {}
    if not isinstance(data, dict):
        msg = f'{path}:1: the file must be a mapping of node names to ros__parameters blocks'
        raise BadConfigError(msg)
    # (node or '*', key, values) in file order; later sections win, as rcl merges them
    sections: list[tuple[str, str, dict[str, Any]]] = []
    for key, block in data.items():
        # /**/smc_controller, smc_controller, /robot1/smc_controller: the last name token
        node = str(key).rstrip('/').rsplit('/', 1)[-1]
        if '*' not in node and node not in NODE_NAMES:
            msg = (f'{path}:{lines.get(str(key), 1)}: unknown node {key!r}; '
                   f'valid: {", ".join(NODE_NAMES)} (as /**/NAME, NAME or /NS/NAME), '
                   f'or a wildcard section such as /**')
            raise BadConfigError(msg)
        if not isinstance(block, dict) or not isinstance(block.get('ros__parameters'), dict):
            msg = f'{path}:{lines.get(str(key), 1)}: node {key!r} needs a ros__parameters mapping'
            raise BadConfigError(msg)
        extra = [k for k in block if k != 'ros__parameters']
        if extra:
            msg = (f'{path}:{lines.get(f"{key}.{extra[0]}", 1)}: node {key!r}: only '
                   f'ros__parameters is allowed, got {extra[0]!r}')
            raise BadConfigError(msg)
        sections.append(('*' if '*' in node else node, str(key),
                         flatten(block['ros__parameters'])))
    blocks: dict[str, dict[str, Any]] = {}
    for node in NODE_NAMES:
        # a wildcard section gives a node only the names it has (others are ignored, as
        # the nodes ignore them)
        known = {s.name for s in SCHEMAS.get(node, ())} | set(BUILTIN_PARAMS)
        for target, key, values in sections:
            if target not in (node, '*'):
                continue
            for name, val in values.items():
                if target == '*' and name not in known:
                    continue
                blocks.setdefault(node, {})[name] = val
                lines[f'{node}:{name}'] = lines.get(f'{key}.ros__parameters.{name}', 1)
    flat: dict[str, dict[str, Any]] = {}
    for node in SCHEMAS:
        values = blocks.get(node, {})
        try:
            flat[node] = validate_flat(node, values)
        except ValueError as exc:
            # the line of the parameter the error is about; else the node's (its invariants)
            bad = exc.name if isinstance(exc, ParameterError) else None
            lineno = lines.get(f'{node}:{bad}', 1) if bad else lines.get(str(node), 1)
            msg = f'{path}:{lineno}: node {node!r}: {exc}'
            raise BadConfigError(msg) from None
    ref, ctl, rob = flat['reference_publisher'], flat['smc_controller'], flat['sim_robot']
    try:
        traj = trajectory_from(ref, path.parent)
    except ValueError as exc:
        msg = f'{path}: node reference_publisher: {exc}'
        raise BadConfigError(msg) from None
    duration = ref['duration'] if ref['duration'] > 0.0 else float(traj.duration)
    if not duration > 0.0:
        msg = f'{path}: node reference_publisher: parameter duration must be > 0 [s]'
        raise BadConfigError(msg)
    lockstep = bool(rob['lockstep'])
    if lockstep:
        if not (ctl['lockstep'] and ref['lockstep']):
            msg = (f'{path}: sim_robot lockstep is true: smc_controller and reference_publisher '
                   f'need lockstep: true too (got {ctl["lockstep"]}, {ref["lockstep"]})')
            raise BadConfigError(msg)
        if not (ctl['dt'] == rob['dt'] == ref['dt']):
            msg = (f'{path}: lockstep needs one period: dt of smc_controller, sim_robot and '
                   f'reference_publisher differ ({ctl["dt"]}, {rob["dt"]}, {ref["dt"]})')
            raise BadConfigError(msg)
    want_in = 'torque' if ctl['output_mode'] == 'torque' else 'velocity'
    if rob['input_mode'] != want_in:
        msg = (f'{path}: smc_controller output_mode {ctl["output_mode"]!r} needs sim_robot '
               f'input_mode {want_in!r}, got {rob["input_mode"]!r}')
        raise BadConfigError(msg)
    return Config(
        controller=controller_params_from(ctl),
        disturbance=disturbance_params_from(rob),
        robot=robot_params_from(rob),
        trajectory=traj,
        trajectory_name=ref['trajectory'],
        duration=float(duration),
        dt=float(ctl['dt']),
        initial_pose=(rob['initial.x'], rob['initial.y'], rob['initial.theta']),
        initial_velocity=(rob['initial.v'], rob['initial.w']),
        output_mode=ctl['output_mode'],
        cmd_vel_type=ctl['cmd_vel_type'],
        input_mode=rob['input_mode'],
        lockstep=lockstep,
        robot_dt=float(rob['dt']),
        reference_dt=float(ref['dt']),
        path=str(path),
        params=flat,
        recorder=dict(blocks.get('bag_recorder', {})),
        explicit={node: tuple(blocks.get(node, {})) for node in SCHEMAS},
    )
