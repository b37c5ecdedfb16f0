"""
``smc-tracker run``: the nodes as separate processes over DDS, recorded to a bag.

Starts, as a launch file would, ``bag_recorder`` first, then ``smc_controller``
and ``reference_publisher``, and ``sim_robot`` last (each ``python -m
smc_tracker.ros.<module> --ros-args --params-file <config> -p ...``): the robot
makes time go (the reference starts at its first odometry), so by then every
reader of the run's topics is on the graph. It shows progress, stops at the end (the
reference says it is finished, or ``--duration`` is reached) or on Ctrl-C
(SIGINT to every node, the recorder last; SIGTERM, then SIGKILL to a node
that does not exit), and prints the run's metrics computed from the bag (the
keys of ``smc-tracker simulate --json``).

With no arguments: the package's ``config/smc_tracker.yaml`` (the paper's
Condition 2 with the proposed law). DDS: localhost discovery only; the domain
is ``--domain-id``, else the environment's ``ROS_DOMAIN_ID``, else a free one.
``--initial-pose X,Y,THETA`` starts the simulated robot there (its
parameters ``initial.x``, ``initial.y``, ``initial.theta``; every robot of a
fleet).

With ``--robots N`` the robots' nodes run in one ``fleet`` process
(``smc_tracker.ros.fleet``: namespaces ``robot1`` ... ``robotN``, under
``--namespace`` if given) and the recorder in its own; every robot's topics go
to the one bag, and the metrics are printed per robot (``--json``: one object
per namespace). ``--trajectories A,B`` gives the robots their trajectories in
turn. ``/diagnostics`` is recorded in every run.

``--robot physical`` runs ``physical_robot`` (MuJoCo physics, encoder
odometry; its ``physical_robot`` section of the config) in the robot's place,
in the config's input mode, and records its ``ground_truth`` too.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from datetime import datetime
import functools
import math
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import time
from typing import Any, Sequence, TYPE_CHECKING

from smc_tracker import interface as ifc
from smc_tracker.errors import BadBagError, BadConfigError, BadInputError
from smc_tracker.tools import options

if TYPE_CHECKING:  # numpy and the bag reader are imported when a run's metrics are computed
    from smc_tracker.core.metrics import Metrics

__all__ = ['NODES', 'GraphProcess', 'Graph', 'add_arguments', 'main', 'find_config',
           'node_overrides', 'make_graph', 'launch', 'start_graph', 'namespaced_params_file',
           'pick_domain_id', 'metrics_of_bag', 'read_bag_run', 'fleet_namespaces',
           'fleet_params_file', 'recorder_topics', 'launch_fleet', 'FLEET_MODULE',
           'activate_managed']

# node name -> module (console script) in start order; the recorder is stopped last
NODES = {
    'bag_recorder': 'smc_tracker.ros.recorder_node',
    'sim_robot': 'smc_tracker.ros.robot_node',
    'smc_controller': 'smc_tracker.ros.controller_node',
    'reference_publisher': 'smc_tracker.ros.reference_node',
}
# recorded besides the recorder's defaults: the trajectory given to the controller and the
# one it tracks (with its resolved start), so analyze evaluates it at each odometry stamp
TRAJECTORY_TOPICS = {
    'trajectory': ('trajectory_msgs/msg/MultiDOFJointTrajectory', 'reliable,transient_local,1'),
    'active_trajectory': ('trajectory_msgs/msg/MultiDOFJointTrajectory',
                          'reliable,transient_local,1'),
}
# the health of every node on the graph (absolute, as diagnostic_updater publishes it)
DIAGNOSTICS_TOPICS = {
    '/diagnostics': ('diagnostic_msgs/msg/DiagnosticArray', 'reliable,volatile,10'),
}
FLEET_MODULE = 'smc_tracker.ros.fleet'
# --robot: the module that plays the robot (its process is the graph's 'sim_robot')
ROBOTS = {'sim': 'smc_tracker.ros.robot_node', 'physical': 'smc_tracker.ros.physical_robot_node'}
GROUND_TRUTH_TOPIC = {'ground_truth': (ifc.TOPIC_TYPES[ifc.ODOM], ifc.TOPIC_QOS[ifc.ODOM].text)}
STOP_ORDER = ('sim_robot', 'smc_controller', 'reference_publisher', 'fleet', 'bag_recorder')
STARTUP_TIMEOUT = 30.0   # [s] for a node to appear on the graph
STOP_TIMEOUT = 10.0      # [s] after SIGINT before SIGTERM, then as long again before SIGKILL
MATCH_SETTLE = 0.5       # [s] for endpoints seen on the graph to match each other
RT_NODES = ('smc_controller', 'reference_publisher', 'sim_robot', 'fleet')  # the control loop
RT_PRIORITY_MAX = 99     # SCHED_FIFO priorities are 1..99 on Linux
END_LINGER = 0.3         # [s] recording continues this long after the robot stopped
# the option groups of smc_tracker.tools.options this command has
SHARED = ('trajectory', 'controller', 'initial_pose')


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


def add_arguments(parser: argparse.ArgumentParser, shared: bool = True) -> None:
    """Options of ``smc-tracker run`` (``shared``: with the groups of :data:`SHARED` too)."""
    if shared:
        options.add_groups(parser, SHARED)
    parser.add_argument('--config', metavar='FILE.yaml', default=None,
                        help='parameter file (default: the package config/smc_tracker.yaml)')
    parser.add_argument('--duration', metavar='S', type=float, default=None,
                        help='run length after the start [s] (default: the trajectory)')
    parser.add_argument('--bag', metavar='DIR', default=None,
                        help='bag directory to create (default bags/run-<timestamp>)')
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap',
                        help='bag storage (default mcap, as Jazzy rosbag2)')
    parser.add_argument('--json', metavar='OUT.json', default=None,
                        help='write the metrics as JSON (keys of core.metrics.METRIC_KEYS)')
    parser.add_argument('--namespace', metavar='NS', default='',
                        help='run the nodes in this namespace (topics become /NS/...)')
    parser.add_argument('--domain-id', metavar='N', type=int, default=None,
                        help='ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID, else a free one)')
    parser.add_argument('--lockstep', action='store_true',
                        help='deterministic run on simulation time: the robot steps once the '
                             'command for the step has arrived (equals the offline simulation)')
    parser.add_argument('--robots', metavar='N', type=int, default=None,
                        help='N robots (namespaces robot1..robotN) in one fleet process, the '
                             'recorder in its own (default: one robot, a process per node)')
    parser.add_argument('--trajectories', metavar='T,T', default=None,
                        help='with --robots: the trajectories of the robots, in turn')
    parser.add_argument('--rt-priority', metavar='N', type=int, default=0,
                        help='run the control loop (controller, reference publisher, robot; '
                             'the fleet) under SCHED_FIFO at priority N (1-99), so that other '
                             'work on the machine cannot delay a command past the next '
                             'control period; 0 = normal scheduling (default). Needs root, '
                             'CAP_SYS_NICE or an rtprio limit (README: real-time scheduling)')
    parser.add_argument('--robot', choices=tuple(ROBOTS), default='sim',
                        help="sim: sim_robot (the controller's own model); physical: "
                             'physical_robot (MuJoCo, encoder odometry, ground_truth)')
    parser.add_argument('--managed', action='store_true',
                        help='smc_controller as a lifecycle node (managed: true), configured '
                             'and activated here before the robot starts (one robot)')
    parser.add_argument('--quiet', action='store_true', help='no progress lines')


def node_overrides(args: argparse.Namespace) -> dict[str, dict[str, Any]]:
    """``-p`` overrides per node from the command-line options."""
    over: dict[str, dict[str, Any]] = {n: {} for n in NODES}
    traj = args.trajectory
    if args.waypoints:
        if traj not in (None, 'waypoints'):
            msg = ('--waypoints is only used with --trajectory waypoints, '
                   f'got --trajectory {traj}')
            raise BadInputError(msg)
        wp = Path(args.waypoints)
        if not wp.is_file():
            msg = f'--waypoints: file {args.waypoints!r} does not exist'
            raise BadInputError(msg)
        over['reference_publisher']['waypoints.file'] = str(wp.resolve())
        traj = 'waypoints'
    if traj == 'waypoints' and not args.waypoints:
        msg = '--waypoints FILE.csv is required with --trajectory waypoints'
        raise BadInputError(msg)
    if traj is not None:
        over['reference_publisher']['trajectory'] = traj
    if args.duration is not None:
        if not (math.isfinite(args.duration) and args.duration > 0.0):
            msg = f'--duration must be a finite number > 0 [s], got {args.duration!r}'
            raise BadInputError(msg)
        over['reference_publisher']['duration'] = float(args.duration)
    if args.law is not None:
        over['smc_controller']['law'] = args.law
    if args.controller is not None:
        over['smc_controller']['controller'] = args.controller
    if getattr(args, 'initial_pose', None) is not None:   # the simulated robot's start
        x, y, theta = options.parse_pose(args.initial_pose)
        over['sim_robot'].update({'initial.x': x, 'initial.y': y, 'initial.theta': theta})
    if getattr(args, 'managed', False):
        if getattr(args, 'robots', None) is not None:
            msg = '--managed starts one robot; it is not available with --robots'
            raise BadInputError(msg)
        over['smc_controller']['managed'] = True
    if getattr(args, 'lockstep', False):
        for n in ('sim_robot', 'smc_controller', 'reference_publisher'):
            over[n].update(lockstep=True, use_sim_time=True)
        over['sim_robot']['publish_clock'] = True
        # odom subscribers before the first step: recorder, controller, reference publisher
        over['sim_robot']['lockstep_subscribers'] = 3
    else:  # the same readers must have matched before a free-running robot starts
        over['sim_robot']['start_subscribers'] = 3
    return over


def _param_text(value: Any) -> str:
    """Format a value as ``-p name:=value`` text (YAML, as rcl parses it)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ('.nan' if math.isnan(value) else
                                                         ('.inf' if value > 0 else '-.inf'))
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_param_text(v) if not isinstance(v, str) else repr(v)
                               for v in value) + ']'
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    return str(value)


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


def _domain_is_quiet(domain_id: int, wait: float = 0.6) -> bool:
    """Whether no ROS node is seen on ``domain_id`` (localhost discovery) within ``wait``."""
    import rclpy
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        node = rclpy.create_node('smc_tracker_domain_probe', context=ctx,
                                 enable_rosout=False, start_parameter_services=False)
        time.sleep(wait)
        names = [n for n in node.get_node_names() if n != 'smc_tracker_domain_probe']
        node.destroy_node()
        return not names
    finally:
        rclpy.try_shutdown(context=ctx)


def pick_domain_id(requested: int | None) -> int:
    """Choose ``requested``, else ``$ROS_DOMAIN_ID``, else a domain in [1, 101] with no node."""
    if requested is not None:
        if not 0 <= requested <= 232:
            msg = f'--domain-id must be in [0, 232], got {requested}'
            raise BadInputError(msg)
        return requested
    env = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if env:
        try:
            return int(env)
        except ValueError:
            msg = f'ROS_DOMAIN_ID must be an integer, got {env!r}'
            raise BadInputError(msg) from None
    candidates = random.sample(range(1, 102), 8)
    for d in candidates:
        if _domain_is_quiet(d):
            return d
    return candidates[-1]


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
    from smc_tracker.interface import LOCKSTEP_RECORDER_DEPTH
    parts = qos_text.split(',')
    if len(parts) != 3 or parts[1] != 'volatile':
        return qos_text
    depth = max(int(parts[2]), LOCKSTEP_RECORDER_DEPTH)
    return f'{parts[0]},{parts[1]},{depth}'


def lockstep_readers(topics: Sequence[str] | None, output_mode: str) -> dict[str, int]:
    """
    Return the controller's lockstep reader counts for a run recording ``topics``.

    The first command waits for them, so that the recorder gets every row: the
    command topic is read by the robot and, when recorded, the recorder;
    ``controller_state`` by this process's monitor and, when recorded, the
    recorder. ``topics`` None: the recorder's defaults (both recorded).
    """
    from smc_tracker.params.schema import RECORDED_TOPICS   # the recorder's default topics
    names = {str(t).rstrip('/').rsplit('/', 1)[-1] for t in (topics or RECORDED_TOPICS)}
    cmd = 'cmd_vel' if output_mode == 'cmd_vel' else 'wheel_torques'
    return {'lockstep_command_subscribers': 1 + (cmd in names),
            'lockstep_state_subscribers': 1 + ('controller_state' in names)}


def check_rt_priority(priority: int) -> None:
    """
    Refuse a ``--rt-priority`` that is out of range or that this process may not use.

    The check sets SCHED_FIFO on the calling thread and restores normal
    scheduling at once: what the node processes would be refused is refused
    here, before any node starts.
    """
    if priority == 0:
        return
    if not 1 <= priority <= RT_PRIORITY_MAX:
        msg = f'--rt-priority must be 0 (off) or 1..{RT_PRIORITY_MAX}, got {priority}'
        raise BadInputError(msg)
    if not hasattr(os, 'SCHED_FIFO'):
        msg = f'--rt-priority {priority}: SCHED_FIFO is not available on this system'
        raise BadInputError(msg)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        msg = (f'--rt-priority {priority}: SCHED_FIFO refused ({exc}); run as root, with '
               'CAP_SYS_NICE, or raise the rtprio limit (/etc/security/limits.conf)')
        raise BadInputError(msg) from None
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def fifo_preexec(priority: int) -> Any:
    """Return a ``preexec_fn`` putting the child under SCHED_FIFO ``priority`` (None for 0)."""
    if priority == 0:
        return None

    def setup() -> None:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    return setup


@dataclass
class GraphProcess:
    """One node process."""

    name: str
    proc: subprocess.Popen
    log: Path

    def tail(self, n: int = 15) -> str:
        """Return the last ``n`` lines of the node's log."""
        try:
            lines = self.log.read_text(errors='replace').splitlines()
        except OSError:
            return ''
        return '\n'.join(lines[-n:])


@dataclass
class Graph:
    """The node processes of one run (see :func:`start_graph`)."""

    domain_id: int
    namespace: str
    bag: Path
    log_dir: Path
    env: dict[str, str]
    params_file: Path
    procs: list[GraphProcess] = field(default_factory=list)
    rt_priority: int = 0     # SCHED_FIFO priority of the RT_NODES (0: normal scheduling)
    robot: str = 'sim'       # which robot plays 'sim_robot' (ROBOTS)

    def topic(self, name: str) -> str:
        """Fully qualified name of a relative topic in the graph's namespace."""
        if name.startswith('/'):
            return name
        ns = self.namespace.strip('/')
        return f'/{ns}/{name}' if ns else f'/{name}'

    def start(self, node: str, overrides: dict[str, Any],
              before: Sequence[str] = (), params_files: Sequence[Path] = ()) -> GraphProcess:
        """
        Start one node process with the params file and ``-p`` overrides.

        ``node`` is a name of :data:`NODES` or ``'fleet'`` (``before``: its own
        options; ``params_files``: more files after the graph's).
        """
        module = FLEET_MODULE if node == 'fleet' else NODES[node]
        if node == 'sim_robot':
            module = ROBOTS[self.robot]
        cmd = [sys.executable, '-m', module, *before, '--ros-args', '--params-file',
               str(self.params_file)]
        for extra in params_files:
            cmd += ['--params-file', str(extra)]
        if self.namespace.strip('/') and node != 'fleet':
            cmd += ['-r', f'__ns:=/{self.namespace.strip("/")}']
        for k, v in overrides.items():
            cmd += ['-p', f'{k}:={_param_text(v)}']
        log = self.log_dir / f'{node}.log'
        with open(log, 'w') as out:
            out.write(' '.join(cmd) + '\n')
            out.flush()
            preexec = fifo_preexec(self.rt_priority) if node in RT_NODES else None
            proc = subprocess.Popen(cmd, env=self.env, stdout=out, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, start_new_session=True,
                                    preexec_fn=preexec)
        gp = GraphProcess(node, proc, log)
        self.procs.append(gp)
        return gp

    def dead(self) -> list[GraphProcess]:
        """Return the processes that have exited."""
        return [p for p in self.procs if p.proc.poll() is not None]

    def stop(self, timeout: float = STOP_TIMEOUT) -> dict[str, int]:
        """
        Stop the nodes: SIGINT, then SIGTERM / SIGKILL if one does not exit; exit codes.

        The robot goes first (no odometry after the end), the recorder last
        (it records everything the others sent).
        """
        rank = {n: i for i, n in enumerate(STOP_ORDER)}
        order = sorted(self.procs, key=lambda p: rank.get(p.name, 1))
        groups = [[p for p in order if p.name == 'sim_robot'],
                  [p for p in order if p.name not in ('sim_robot', 'bag_recorder', 'fleet')],
                  [p for p in order if p.name == 'fleet'],
                  [p for p in order if p.name == 'bag_recorder']]
        for group in groups:
            for p in group:
                if p.proc.poll() is None:
                    p.proc.send_signal(signal.SIGINT)
            for p in group:
                _wait_escalate(p.proc, timeout)
        return {p.name: int(p.proc.returncode) for p in self.procs}


def _wait_escalate(proc: subprocess.Popen, timeout: float) -> None:
    for sig in (None, signal.SIGTERM, signal.SIGKILL):
        if sig is not None and proc.poll() is None:
            proc.send_signal(sig)
        try:
            proc.wait(timeout)
            return
        except subprocess.TimeoutExpired:
            continue
    proc.wait()


def fleet_namespaces(robots: int, namespace: str = '') -> list[str]:
    """Return the namespaces of ``robots`` robots (``robot1``...; under ``namespace``)."""
    if not 1 <= robots <= 1000:
        msg = f'--robots must be in [1, 1000], got {robots}'
        raise BadInputError(msg)
    pre = namespace.strip('/')
    return [f'{pre}/robot{i}' if pre else f'robot{i}' for i in range(1, robots + 1)]


def fleet_params_file(overrides: dict[str, dict[str, Any]], namespaces: Sequence[str],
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


def recorder_topics(topics: dict[str, tuple[str, str]], namespaces: Sequence[str]
                    ) -> dict[str, tuple[str, str]]:
    """Return the recorder topics of robots in ``namespaces`` (absolute names stay once)."""
    out: dict[str, tuple[str, str]] = {}
    for ns in namespaces:
        for name, spec in topics.items():
            out[name if name.startswith('/') else f'/{ns}/{name}'] = spec
    return out


def make_graph(config: Path, bag: Path, domain_id: int, namespace: str = '',
               log_dir: Path | None = None, force_namespaced: bool = False) -> Graph:
    """Prepare a :class:`Graph`: environment, log directory, params file; no process yet."""
    log_dir = log_dir or bag.parent / f'{bag.name}_logs'
    log_dir.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    pkg_root = str(Path(__file__).resolve().parents[2])
    env['PYTHONPATH'] = pkg_root + (os.pathsep + env['PYTHONPATH']
                                    if env.get('PYTHONPATH') else '')
    params_file = config
    if namespace.strip('/') or force_namespaced:
        params_file = namespaced_params_file(config, log_dir / 'params.yaml')
    return Graph(domain_id, namespace, bag, log_dir, env, params_file)


def launch(graph: Graph, overrides: dict[str, dict[str, Any]], monitor: Any,
           storage: str = 'mcap') -> None:
    """
    Start the four nodes in order: recorder, controller, reference publisher, robot.

    ``monitor``: an rclpy node on the graph's domain, used to watch the
    graph (subscriber and publisher counts). On any error (or Ctrl-C) the
    caller stops what was started with :meth:`Graph.stop`.
    """
    rec = dict(overrides.get('bag_recorder', {}))
    rec.setdefault('bag_path', str(graph.bag.resolve()))
    rec.setdefault('storage', storage)
    graph.start('bag_recorder', rec)
    _wait_graph(graph, monitor, {'odom': 1, 'controller_state': 1, 'reference': 1})
    graph.start('smc_controller', overrides.get('smc_controller', {}))
    if overrides.get('smc_controller', {}).get('managed'):
        activate_managed(monitor, graph.topic('smc_controller'))
    graph.start('reference_publisher', overrides.get('reference_publisher', {}))
    # the robot last: it makes time go; by then every reader of what it starts exists
    # (the controller reads the whole trajectory; the recorder also the point stream)
    _wait_graph(graph, monitor, {'odom': 2, 'trajectory': 2, 'reference': 1},
                {'trajectory': 1, 'reference': 1})
    time.sleep(MATCH_SETTLE)
    graph.start('sim_robot', overrides.get('sim_robot', {}))
    _wait_graph(graph, monitor, {'wheel_torques': 1}, {'odom': 1})


def activate_managed(node: Any, target: str, timeout: float = STARTUP_TIMEOUT) -> None:
    """
    Configure, then activate the lifecycle node ``target`` (its change_state service).

    ``node``: an rclpy node in an executor (the run's monitor); RuntimeError
    names the transition that failed or timed out.
    """
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState
    client = node.create_client(ChangeState, f'{target}/change_state')
    try:
        for tid, name in ((Transition.TRANSITION_CONFIGURE, 'configure'),
                          (Transition.TRANSITION_ACTIVATE, 'activate')):
            end = time.monotonic() + timeout
            while not client.service_is_ready():
                if time.monotonic() > end:
                    msg = f'{target}/change_state did not come up within {timeout:g} s'
                    raise RuntimeError(msg)
                node.executor.spin_once(timeout_sec=0.05)
            fut = client.call_async(ChangeState.Request(transition=Transition(id=tid)))
            while not fut.done():
                if time.monotonic() > end:
                    msg = f'{target}: {name} not answered within {timeout:g} s'
                    raise RuntimeError(msg)
                node.executor.spin_once(timeout_sec=0.05)
            if not fut.result().success:
                msg = f'{target}: the {name} transition failed'
                raise RuntimeError(msg)
    finally:
        node.destroy_client(client)


def launch_fleet(graph: Graph, namespaces: Sequence[str],
                 overrides: dict[str, dict[str, Any]], monitor: Any, storage: str = 'mcap',
                 trajectories: Sequence[str] = ()) -> None:
    """
    Start the recorder, then one ``fleet`` process with every robot's nodes.

    The fleet creates its robots once its controllers hold their
    trajectories; each robot waits for its odometry readers (recorder,
    controller, reference publisher: ``start_subscribers``) before it steps.
    """
    rec = dict(overrides.get('bag_recorder', {}))
    rec.setdefault('bag_path', str(graph.bag.resolve()))
    rec.setdefault('storage', storage)
    graph.start('bag_recorder', rec)
    _wait_graph(graph, monitor, {f'/{ns}/odom': 1 for ns in namespaces})
    extra = fleet_params_file(overrides, namespaces, trajectories,
                              graph.log_dir / 'fleet_overrides.yaml')
    graph.start('fleet', {}, before=['--namespaces', ','.join(namespaces)],
                params_files=[extra])
    _wait_graph(graph, monitor, {}, {f'/{ns}/odom': 1 for ns in namespaces},
                timeout=STARTUP_TIMEOUT * 2)


def start_graph(config: Path, overrides: dict[str, dict[str, Any]], bag: Path,
                domain_id: int, namespace: str = '', storage: str = 'mcap',
                log_dir: Path | None = None, monitor: Any = None) -> Graph:
    """Make and launch a graph (:func:`make_graph`, :func:`launch`); stopped on failure."""
    graph = make_graph(config, bag, domain_id, namespace, log_dir)
    try:
        launch(graph, overrides, monitor, storage)
    except BaseException:  # Ctrl-C or any failure: stop the nodes started so far, re-raise
        graph.stop()
        raise
    return graph


def _wait_graph(graph: Graph, monitor: Any, subscribers: dict[str, int],
                publishers: dict[str, int] | None = None,
                timeout: float = STARTUP_TIMEOUT) -> None:
    """Wait until the topics have at least these many subscribers / publishers."""
    publishers = publishers or {}
    deadline = time.monotonic() + timeout
    while True:
        counts = {f'{t} subscribers': (monitor.count_subscribers(graph.topic(t)), n)
                  for t, n in subscribers.items()}
        counts.update({f'{t} publishers': (monitor.count_publishers(graph.topic(t)), n)
                       for t, n in publishers.items()})
        if all(have >= n for have, n in counts.values()):
            return
        for p in graph.dead():
            msg = (f'node {p.name} exited with code {p.proc.returncode} during start-up; '
                   f'its log ({p.log}):\n{p.tail()}')
            raise RuntimeError(msg)
        if time.monotonic() > deadline:
            msg = (f'start-up timed out after {timeout} s waiting for (have, need) {counts}; '
                   f'logs in {graph.log_dir}')
            raise RuntimeError(msg)
        time.sleep(0.05)


class _Monitor:
    """In-process rclpy node: reference_finished and controller_state, for progress."""

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, QoSProfile
        from std_msgs.msg import Bool, Float64MultiArray
        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node('smc_tracker_run_monitor', context=self.ctx,
                                      enable_rosout=False)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.finished = False
        self.state_count = 0
        self.t = math.nan
        self.t_first = math.nan
        self.pos_err = math.nan
        self._fields: tuple[str, ...] = ()
        self._qos_latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._Bool = Bool
        self._Array = Float64MultiArray
        self._pending: set[str] = set()

    def watch(self, graph: Graph, namespaces: Sequence[str] = ()) -> None:
        """
        Subscribe to the graph's ``reference_finished`` and ``controller_state``.

        With ``namespaces`` (a fleet): finished once every robot's reference is;
        the progress is the first robot's.
        """
        names = [f'/{ns}/' for ns in namespaces] or [graph.topic('')]
        self._pending = set(names)
        for pre in names:
            self.node.create_subscription(
                self._Bool, f'{pre}reference_finished',
                functools.partial(self._on_finished, pre=pre), self._qos_latched)
        self.node.create_subscription(self._Array, f'{names[0]}controller_state',
                                      self._on_state, 10)

    def _on_finished(self, msg: Any, pre: str = '') -> None:
        if bool(msg.data):
            self._pending.discard(pre)
        self.finished = self.finished or not self._pending

    def _on_state(self, msg: Any) -> None:
        if not self._fields and msg.layout.dim and msg.layout.dim[0].label:
            self._fields = tuple(s.strip() for s in msg.layout.dim[0].label.split(','))
        f = self._fields or ('t', 'xe', 'ye')
        try:
            row = dict(zip(f, msg.data))
            if float(row.get('status', 0.0)) != 0.0:
                return  # waiting / stale / stop rows carry the controller's clock, not a step
            self.state_count += 1
            self.t = float(row['t'])
            self.pos_err = math.hypot(float(row['xe']), float(row['ye']))
        except (KeyError, ValueError):
            return
        if math.isnan(self.t_first):
            self.t_first = self.t

    def spin_for(self, seconds: float) -> None:
        """Process callbacks for ``seconds`` [s]."""
        end = time.monotonic() + seconds
        while True:
            left = end - time.monotonic()
            if left <= 0:
                return
            self.executor.spin_once(timeout_sec=min(left, 0.05))

    def close(self) -> None:
        """Destroy the node and shut its context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.ctx)


def read_bag_run(bag: Path, namespace: str = '', duration: float | None = None) -> Any:
    """Read a run of this package from ``bag`` (``bag.read.read_run``), trimmed to ``duration``."""
    from smc_tracker.bag.read import read_run
    from smc_tracker.bag.run_data import trim_run
    ns = namespace.strip('/')
    pre = f'/{ns}/' if ns else ''
    command = None
    if ns:   # a bag of many robots: this robot's command topic
        from rosbags.rosbag2 import Reader
        with Reader(bag) as reader:
            names = {c.topic for c in reader.connections}
        command = next((f'{pre}{c}' for c in ('wheel_torques', 'cmd_vel')
                        if f'{pre}{c}' in names), None)
    run = read_run(bag, odom=f'{pre}odom', reference=f'{pre}reference', command=command,
                   state=f'{pre}controller_state', progress=False,
                   trajectory=f'{pre}active_trajectory')
    return trim_run(run, duration) if duration is not None else run


def metrics_of_bag(bag: Path, namespace: str = '', duration: float | None = None
                   ) -> Metrics:
    """Metrics (``METRIC_KEYS``) of a recorded run over its first ``duration`` [s]."""
    from smc_tracker.analysis.metrics import metrics_from_run
    return metrics_from_run(read_bag_run(bag, namespace, duration))


def _fleet_options(args: argparse.Namespace) -> tuple[list[str], list[str]]:
    """Return the fleet's namespaces and trajectories (empty: no fleet), checked."""
    from smc_tracker.params import TRAJECTORIES
    robots = getattr(args, 'robots', None)
    text = getattr(args, 'trajectories', None)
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
    if getattr(args, 'lockstep', False):
        msg = '--lockstep is not available with --robots (one /clock per graph)'
        raise BadInputError(msg)
    return fleet_namespaces(robots, args.namespace), trajectories


def _sigterm(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def main(args: argparse.Namespace) -> int:
    """Run ``smc-tracker run``; returns the exit code."""
    from smc_tracker.tools.simulate_cmd import format_metrics, write_metrics_json

    rt_priority = int(getattr(args, 'rt_priority', 0) or 0)
    check_rt_priority(rt_priority)     # before anything else: nothing starts if refused
    config = Path(args.config) if args.config else find_config()
    cfg = options.load_config(str(config))  # fails early, naming the file and line
    overrides = node_overrides(args)
    namespaces, trajectories = _fleet_options(args)
    robot = getattr(args, 'robot', 'sim') or 'sim'
    if robot == 'physical':
        if namespaces:
            msg = '--robot physical is not available with --robots'
            raise BadInputError(msg)
        overrides['sim_robot']['input_mode'] = cfg.input_mode
    rec_cfg = dict(getattr(cfg, 'recorder', {}) or {})
    if not {'topics', 'types', 'qos'} & set(rec_cfg):
        # the package's topics plus the whole trajectories (what the controller tracked)
        from smc_tracker.ros.recorder_node import DEFAULT_TOPICS
        rec_topics = {**DEFAULT_TOPICS, **TRAJECTORY_TOPICS, **DIAGNOSTICS_TOPICS}
        if robot == 'physical':
            rec_topics.update(GROUND_TRUTH_TOPIC)
        if namespaces:
            rec_topics = recorder_topics(rec_topics, namespaces)
        overrides['bag_recorder']['topics'] = list(rec_topics)
        overrides['bag_recorder']['types'] = [
            'geometry_msgs/msg/Twist' if n.rsplit('/', 1)[-1] == 'cmd_vel'
            and cfg.cmd_vel_type == 'unstamped'
            else t for n, (t, _q) in rec_topics.items()]
        overrides['bag_recorder']['qos'] = [
            lockstep_depth(q) if getattr(args, 'lockstep', False) else q
            for _t, q in rec_topics.values()]
    if getattr(args, 'lockstep', False):
        overrides['smc_controller'].update(lockstep_readers(
            overrides['bag_recorder'].get('topics') or rec_cfg.get('topics'), cfg.output_mode))
    if args.json is not None and not str(args.json).strip():
        msg = f'--json needs a path, got {args.json!r}'
        raise BadInputError(msg)
    bag = Path(args.bag) if args.bag else Path('bags') / (
        'run-' + datetime.now().strftime('%Y%m%d-%H%M%S'))
    if bag.exists():
        msg = f'--bag: {str(bag)!r} exists already; a bag is never overwritten'
        raise BadInputError(msg)
    domain = pick_domain_id(args.domain_id)
    ref_flat = dict(cfg.params.get('reference_publisher', {}))
    ref_flat.update(overrides['reference_publisher'])
    duration = float(args.duration) if args.duration is not None else float(cfg.duration)
    traj = ref_flat.get('trajectory', cfg.trajectory_name)
    label = (f'{traj}: {overrides["smc_controller"].get("controller", cfg.controller.controller)}'
             f' law={overrides["smc_controller"].get("law", cfg.controller.law)}')
    sched = f', SCHED_FIFO {rt_priority}' if rt_priority else ''
    print(f'smc-tracker run: {label}, {duration:g} s, domain {domain}{sched}, config {config}',
          flush=True)
    print(f'bag: {bag}', flush=True)

    old_term = signal.signal(signal.SIGTERM, _sigterm)
    monitor = _Monitor(domain)
    graph: Graph | None = None
    interrupted = False
    failed = ''
    try:
        if namespaces:
            graph = make_graph(config, bag, domain, '', force_namespaced=True)
            graph.rt_priority = rt_priority
            monitor.watch(graph, namespaces)
            launch_fleet(graph, namespaces, overrides, monitor.node, args.storage,
                         trajectories)
        else:
            graph = make_graph(config, bag, domain, args.namespace)
            graph.rt_priority = rt_priority
            graph.robot = robot
            monitor.watch(graph)
            launch(graph, overrides, monitor.node, args.storage)
        failed = _supervise(graph, monitor, duration, args.quiet)
    except KeyboardInterrupt:
        interrupted = True
        print('\ninterrupted: stopping the nodes', file=sys.stderr, flush=True)
    except RuntimeError as exc:
        failed = str(exc)
    finally:
        codes = graph.stop() if graph is not None else {}
        monitor.close()
        signal.signal(signal.SIGTERM, old_term)
    bad = {n: c for n, c in codes.items() if c not in (0, -signal.SIGINT, 130)}
    print('nodes stopped: ' + ', '.join(f'{n} {c}' for n, c in codes.items()), flush=True)
    if failed:
        print(f'smc-tracker run: error: {failed}', file=sys.stderr)
        return 1
    if not bag.exists():
        print(f'smc-tracker run: error: no bag at {bag}', file=sys.stderr)
        return 1
    try:
        if namespaces:
            per_robot = {ns: metrics_of_bag(bag, ns, duration) for ns in namespaces}
        else:
            metrics = metrics_of_bag(bag, args.namespace, duration)
    except BadBagError as exc:
        if not interrupted:
            raise
        print(f'interrupted before the run produced data; no metrics ({exc})', file=sys.stderr)
        return 130
    if namespaces:
        import json
        for ns, m in per_robot.items():
            print(format_metrics(m, title=f'metrics of /{ns} from {bag}'))
        if args.json:
            from smc_tracker.tools.simulate_cmd import json_metrics
            Path(args.json).write_text(json.dumps(
                {ns: json_metrics(m) for ns, m in per_robot.items()}, indent=2,
                allow_nan=False) + '\n')
    else:
        print(format_metrics(metrics, title=f'metrics from {bag}'))
        if args.json:
            write_metrics_json(args.json, metrics)
    if bad:
        print('smc-tracker run: warning: nodes exited with errors: '
              + ', '.join(f'{n} {c}' for n, c in bad.items()), file=sys.stderr)
        return 1
    return 130 if interrupted else 0


def _supervise(graph: Graph, monitor: _Monitor, duration: float, quiet: bool) -> str:
    """Wait for the end of the run; return '' or the reason it failed."""
    tty = sys.stdout.isatty()
    start_wall = time.monotonic()
    started_at: float | None = None
    last_print = 0.0
    while True:
        monitor.spin_for(0.1)
        now = time.monotonic()
        for p in graph.dead():
            return (f'node {p.name} exited with code {p.proc.returncode} during the run; '
                    f'its log ({p.log}):\n{p.tail()}')
        if started_at is None and monitor.state_count:
            started_at = now
        if started_at is None and now - start_wall > STARTUP_TIMEOUT:
            return (f'no controller_state within {STARTUP_TIMEOUT} s of the start; '
                    f'logs in {graph.log_dir}')
        if monitor.finished:
            break
        if started_at is not None and monitor.t - monitor.t_first > duration + 1.0:
            break  # the reference did not say it finished: stop at the duration
        if started_at is not None and now - started_at > max(3.0 * duration, duration + 30.0):
            return (f'the run did not finish: {now - started_at:.1f} s of wall time for '
                    f'{duration:g} s of run; logs in {graph.log_dir}')
        if not quiet and started_at is not None and now - last_print >= 1.0:
            last_print = now
            elapsed = monitor.t - monitor.t_first if monitor.state_count else 0.0
            line = (f't = {elapsed:6.2f} / {duration:g} s   position error '
                    f'{monitor.pos_err:8.4f} m   control steps {monitor.state_count}')
            print(('\r' + line) if tty else line, end='' if tty else '\n', flush=True)
    for p in graph.procs:  # the robot first: nothing moves after the end
        if p.name == 'sim_robot' and p.proc.poll() is None:
            p.proc.send_signal(signal.SIGINT)
            _wait_escalate(p.proc, STOP_TIMEOUT)
    monitor.spin_for(END_LINGER)
    if not quiet:
        print(('\r' if tty else '') + f'run finished: {monitor.state_count} control steps',
              flush=True)
    return ''


def _main_argv(argv: Sequence[str] | None = None) -> int:
    from smc_tracker.tools.cli import main as cli_main
    return cli_main(['run', *(sys.argv[1:] if argv is None else argv)])


if __name__ == '__main__':
    sys.exit(_main_argv())
