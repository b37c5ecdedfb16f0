"""
What each node of a graph is told: its ``-p`` overrides and the params files it reads.

A run's options (:class:`~smc_tracker.launcher.run.GraphSpec`, or the
``smc-tracker run`` namespace, which has the same attribute names) become
per-node overrides (:func:`node_overrides`, :func:`recorder_overrides`); the
config becomes a params file whose node keys match in any namespace
(:func:`namespaced_params_file`), and a fleet's overrides a file of their own
(:func:`fleet_params_file`). Topic types and QoS come from
:mod:`smc_tracker.interface` (through the recorder's tables).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
import sys
from typing import Any, Mapping, Sequence

from smc_tracker import interface as ifc
from smc_tracker.errors import BadConfigError, BadInputError

__all__ = ['NODES', 'find_config', 'param_text', 'node_overrides', 'recorder_overrides',
           'namespaced_params_file', 'fleet_params_file', 'fleet_namespaces', 'fleet_options',
           'recorder_topics', 'lockstep_depth', 'lockstep_readers', 'RUN_RECORDED']

# node name -> module (console script) in start order; the recorder is stopped last
NODES = {
    'bag_recorder': 'smc_tracker.ros.recorder_node',
    'sim_robot': 'smc_tracker.ros.robot_node',
    'smc_controller': 'smc_tracker.ros.controller_node',
    'reference_publisher': 'smc_tracker.ros.reference_node',
}
# recorded besides the recorder's defaults: the trajectory given to the controller and the
# one it tracks (with its resolved start), so analyze evaluates it at each odometry stamp;
# and the health of every node on the graph (absolute, as diagnostic_updater publishes it)
RUN_RECORDED = (ifc.TRAJECTORY, ifc.ACTIVE_TRAJECTORY, ifc.DIAGNOSTICS)


def find_config() -> Path:
    """Locate ``smc_tracker.yaml``: next to the package source, else the ament share dir."""
    here = Path(__file__).resolve().parents[2] / 'config' / 'smc_tracker.yaml'
    candidates = [here]
    prefixes = [sys.prefix] + os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
    candidates += [Path(p) / 'share' / 'smc_tracker' / 'config' / 'smc_tracker.yaml'
                   for p in prefixes if p]
    for c in candidates:
        if c.is_file():
            return c
    msg = ('--config: no default config found; looked in '
           + ', '.join(str(c) for c in candidates))
    raise BadConfigError(msg)


def param_text(value: Any) -> str:
    """Format a value as ``-p name:=value`` text (YAML, as rcl parses it)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ('.nan' if math.isnan(value) else
                                                         ('.inf' if value > 0 else '-.inf'))
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(param_text(v) if not isinstance(v, str) else repr(v)
                               for v in value) + ']'
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    return str(value)


def _initial_pose(value: Any) -> tuple[float, float, float]:
    """Return ``--initial-pose`` as (x, y, theta): text 'X,Y,THETA' or three numbers."""
    from smc_tracker.params import inputs
    if isinstance(value, str):
        return inputs.parse_pose(value)
    try:
        x, y, theta = (float(v) for v in value)
    except (TypeError, ValueError):
        msg = f'--initial-pose expects X,Y,THETA, got {value!r}'
        raise BadInputError(msg) from None
    return inputs.parse_pose(f'{x!r},{y!r},{theta!r}')


def node_overrides(spec: Any) -> dict[str, dict[str, Any]]:
    """``-p`` overrides per node from a run's options (a ``GraphSpec`` or the CLI's)."""
    over: dict[str, dict[str, Any]] = {n: {} for n in NODES}
    traj = getattr(spec, 'trajectory', None)
    waypoints = getattr(spec, 'waypoints', None)
    if waypoints:
        if traj not in (None, 'waypoints'):
            msg = ('--waypoints is only used with --trajectory waypoints, '
                   f'got --trajectory {traj}')
            raise BadInputError(msg)
        wp = Path(waypoints)
        if not wp.is_file():
            msg = f'--waypoints: file {str(waypoints)!r} does not exist'
            raise BadInputError(msg)
        over['reference_publisher']['waypoints.file'] = str(wp.resolve())
        traj = 'waypoints'
    if traj == 'waypoints' and not waypoints:
        msg = '--waypoints FILE.csv is required with --trajectory waypoints'
        raise BadInputError(msg)
    if traj is not None:
        over['reference_publisher']['trajectory'] = traj
    duration = getattr(spec, 'duration', None)
    if duration is not None:
        if not (math.isfinite(duration) and duration > 0.0):
            msg = f'--duration must be a finite number > 0 [s], got {duration!r}'
            raise BadInputError(msg)
        over['reference_publisher']['duration'] = float(duration)
    if getattr(spec, 'law', None) is not None:
        over['smc_controller']['law'] = spec.law
    if getattr(spec, 'controller', None) is not None:
        over['smc_controller']['controller'] = spec.controller
    if getattr(spec, 'initial_pose', None) is not None:   # the simulated robot's start
        x, y, theta = _initial_pose(spec.initial_pose)
        over['sim_robot'].update({'initial.x': x, 'initial.y': y, 'initial.theta': theta})
    if getattr(spec, 'managed', False):
        if getattr(spec, 'robots', None) is not None:
            msg = '--managed starts one robot; it is not available with --robots'
            raise BadInputError(msg)
        over['smc_controller']['managed'] = True
    if getattr(spec, 'lockstep', False):
        for n in ('sim_robot', 'smc_controller', 'reference_publisher'):
            over[n].update(lockstep=True, use_sim_time=True)
        over['sim_robot']['publish_clock'] = True
        # odom subscribers before the first step: recorder, controller, reference publisher
        over['sim_robot']['lockstep_subscribers'] = 3
    else:  # the same readers must have matched before a free-running robot starts
        over['sim_robot']['start_subscribers'] = 3
    return over


def recorder_overrides(recorder_cfg: Mapping[str, Any], cmd_vel_type: str, output_mode: str,
                       robot: str, namespaces: Sequence[str], lockstep: bool
                       ) -> dict[str, dict[str, Any]]:
    """
    Return the recorder's (and in lockstep the controller's) overrides of a run.

    Without ``topics`` / ``types`` / ``qos`` in the config's recorder block:
    the package's topics plus :data:`RUN_RECORDED` (and ``ground_truth`` of a
    physical robot), per robot of a fleet, with the type the controller
    publishes on ``cmd_vel`` and, in lockstep, deep queues.
    """
    over: dict[str, dict[str, Any]] = {'bag_recorder': {}, 'smc_controller': {}}
    rec = over['bag_recorder']
    if not {'topics', 'types', 'qos'} & set(recorder_cfg):
        from smc_tracker.ros.bag_topics import DEFAULT_TOPICS, PACKAGE_TOPICS
        topics = {**DEFAULT_TOPICS, **{n: PACKAGE_TOPICS[n] for n in RUN_RECORDED}}
        if robot == 'physical':
            from smc_tracker.ros.physical_robot_node import GROUND_TRUTH
            topics[GROUND_TRUTH] = PACKAGE_TOPICS[ifc.ODOM]
        if namespaces:
            topics = recorder_topics(topics, namespaces)
        rec['topics'] = list(topics)
        rec['types'] = [ifc.TWIST_TYPE if n.rsplit('/', 1)[-1] == ifc.CMD_VEL
                        and cmd_vel_type == 'unstamped' else t for n, (t, _q) in topics.items()]
        rec['qos'] = [lockstep_depth(q) if lockstep else q for _t, q in topics.values()]
    if lockstep:
        over['smc_controller'].update(lockstep_readers(
            rec.get('topics') or recorder_cfg.get('topics'), output_mode))
    return over


def namespaced_params_file(config: Path, out: Path) -> Path:
    """
    Copy ``config`` to ``out`` with node keys ``/**/<node>``.

    A params-file key ``reference_publisher`` matches only the node
    ``/reference_publisher``; ``/**/reference_publisher`` matches it in any
    namespace.
    """
    import yaml
    data = yaml.safe_load(config.read_text())
    if not isinstance(data, dict):
        msg = f'--config {str(config)!r}: expected a mapping of node names'
        raise BadConfigError(msg)
    rewritten = {}
    for key, block in data.items():
        name = str(key).lstrip('/')
        rewritten[name if name.startswith('**/') else f'/**/{name}'] = block
    out.write_text(yaml.safe_dump(rewritten, sort_keys=False))
    return out


def lockstep_depth(qos_text: str) -> str:
    """
    Return a recorder QoS text ('reliability,durability,depth') deep enough for lockstep.

    In lockstep the graph runs as fast as the CPU allows, so the recorder's
    reader of a per-period stream (volatile) must queue deeper than the
    publishers do (``interface.LOCKSTEP_RECORDER_DEPTH``, ten writer histories):
    a busy recorder then falls behind instead of losing messages, and a
    backlog sent when its reader matched late arrives whole. Latched topics
    are left as they are.
    """
    parts = qos_text.split(',')
    if len(parts) != 3 or parts[1] != 'volatile':
        return qos_text
    depth = max(int(parts[2]), ifc.LOCKSTEP_RECORDER_DEPTH)
    return f'{parts[0]},{parts[1]},{depth}'


def lockstep_readers(topics: Sequence[str] | None, output_mode: str) -> dict[str, int]:
    """
    Return the controller's lockstep reader counts for a run recording ``topics``.

    The first command waits for them, so that the recorder gets every row: the
    command topic is read by the robot and, when recorded, the recorder;
    ``controller_state`` by the launcher's monitor and, when recorded, the
    recorder. ``topics`` None: the recorder's defaults (both recorded).
    """
    from smc_tracker.params.schema import RECORDED_TOPICS   # the recorder's default topics
    names = {str(t).rstrip('/').rsplit('/', 1)[-1] for t in (topics or RECORDED_TOPICS)}
    cmd = ifc.CMD_VEL if output_mode == 'cmd_vel' else ifc.WHEEL_TORQUES
    return {'lockstep_command_subscribers': 1 + (cmd in names),
            'lockstep_state_subscribers': 1 + (ifc.CONTROLLER_STATE in names)}


def fleet_namespaces(robots: int, namespace: str = '') -> list[str]:
    """Return the namespaces of ``robots`` robots (``robot1``...; under ``namespace``)."""
    if not 1 <= robots <= 1000:
        msg = f'--robots must be in [1, 1000], got {robots}'
        raise BadInputError(msg)
    pre = namespace.strip('/')
    return [f'{pre}/robot{i}' if pre else f'robot{i}' for i in range(1, robots + 1)]


def fleet_options(spec: Any) -> tuple[list[str], list[str]]:
    """Return the fleet's namespaces and trajectories (empty: no fleet), checked."""
    from smc_tracker.params import TRAJECTORIES
    robots = getattr(spec, 'robots', None)
    given = getattr(spec, 'trajectories', None)
    text = ','.join(given) if isinstance(given, (list, tuple)) else given
    if robots is None:
        if text:
            msg = f'--trajectories {text!r} needs --robots N'
            raise BadInputError(msg)
        return [], []
    trajectories = [t.strip() for t in (text or '').split(',') if t.strip()]
    for t in trajectories:
        if t not in TRAJECTORIES or t == 'waypoints':
            msg = (f'--trajectories: unknown trajectory {t!r}; valid: '
                   f'{", ".join(x for x in TRAJECTORIES if x != "waypoints")}')
            raise BadInputError(msg)
    if getattr(spec, 'lockstep', False):
        msg = '--lockstep is not available with --robots (one /clock per graph)'
        raise BadInputError(msg)
    return fleet_namespaces(robots, getattr(spec, 'namespace', '') or ''), trajectories


def fleet_params_file(overrides: Mapping[str, Mapping[str, Any]], namespaces: Sequence[str],
                      trajectories: Sequence[str], out: Path) -> Path:
    """
    Write the ``-p`` overrides of a fleet as a params file (``/**/<node>`` sections).

    A ``-p`` given to the fleet process would reach every node of it; in a
    file each node gets its own. ``trajectories``: per robot, in turn
    (``/<ns>/reference_publisher`` sections).
    """
    import yaml
    data: dict[str, Any] = {}
    for node, vals in overrides.items():
        if node != 'bag_recorder' and vals:
            data[f'/**/{node}'] = {'ros__parameters': dict(vals)}
    for i, ns in enumerate(namespaces):
        if trajectories:
            traj = trajectories[i % len(trajectories)]
            data[f'/{ns}/reference_publisher'] = {'ros__parameters': {'trajectory': traj}}
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return out


def recorder_topics(topics: Mapping[str, tuple[str, str]], namespaces: Sequence[str]
                    ) -> dict[str, tuple[str, str]]:
    """Return the recorder topics of robots in ``namespaces`` (absolute names stay once)."""
    out: dict[str, tuple[str, str]] = {}
    for ns in namespaces:
        for name, spec in topics.items():
            out[name if name.startswith('/') else f'/{ns}/{name}'] = spec
    return out
