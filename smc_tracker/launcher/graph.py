"""
The package's graph as processes: the nodes started in an order that loses no message.

:func:`make_graph` prepares a :class:`Graph` (environment, log directory,
params file); :func:`launch` starts, as a launch file would, ``bag_recorder``
first, then ``smc_controller`` and ``reference_publisher``, and
``sim_robot`` last, each once the readers of what it publishes are on the
graph (the robot makes time go); :func:`launch_fleet` starts the recorder
and one ``fleet`` process. :meth:`Graph.stop` stops the robot first and the
recorder last.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
import time
from typing import Any, Mapping, Sequence

from smc_tracker import interface as ifc
from smc_tracker.launcher.monitor import activate_managed, STARTUP_TIMEOUT, wait_graph
from smc_tracker.launcher.params import fleet_params_file, namespaced_params_file, NODES
from smc_tracker.launcher.processes import (node_command, NodeProcess, start_node_process,
                                            stop_in_groups, STOP_TIMEOUT)
from smc_tracker.launcher.system import fifo_preexec, node_env

__all__ = ['Graph', 'make_graph', 'launch', 'launch_fleet', 'FLEET_MODULE',
           'ROBOTS', 'RT_NODES', 'STOP_ORDER', 'MATCH_SETTLE']

FLEET_MODULE = 'smc_tracker.ros.fleet'
# which module plays the robot (its process is the graph's 'sim_robot')
ROBOTS = {'sim': 'smc_tracker.ros.robot_node', 'physical': 'smc_tracker.ros.physical_robot_node'}
STOP_ORDER = ('sim_robot', 'smc_controller', 'reference_publisher', 'fleet', 'bag_recorder')
MATCH_SETTLE = 0.5       # [s] for endpoints seen on the graph to match each other
RT_NODES = ('smc_controller', 'reference_publisher', 'sim_robot', 'fleet')  # the control loop


@dataclass
class Graph:
    """The node processes of one run (see :func:`make_graph`)."""

    domain_id: int
    namespace: str
    bag: Path
    log_dir: Path
    env: dict[str, str]
    params_file: Path
    procs: list[NodeProcess] = field(default_factory=list)
    rt_priority: int = 0     # SCHED_FIFO priority of the RT_NODES (0: normal scheduling)
    robot: str = 'sim'       # which robot plays 'sim_robot' (ROBOTS)

    def topic(self, name: str) -> str:
        """Fully qualified name of a relative topic in the graph's namespace."""
        if name.startswith('/'):
            return name
        ns = self.namespace.strip('/')
        return f'/{ns}/{name}' if ns else f'/{name}'

    def start(self, node: str, overrides: Mapping[str, Any],
              before: Sequence[str] = (), params_files: Sequence[Path] = ()) -> NodeProcess:
        """
        Start one node process with the params file and ``-p`` overrides.

        ``node`` is a name of :data:`NODES` or ``'fleet'`` (``before``: its own
        options; ``params_files``: more files after the graph's).
        """
        module = FLEET_MODULE if node == 'fleet' else NODES[node]
        if node == 'sim_robot':
            module = ROBOTS[self.robot]
        cmd = node_command(module, [self.params_file, *params_files], overrides,
                           namespace='' if node == 'fleet' else self.namespace, before=before)
        preexec = fifo_preexec(self.rt_priority) if node in RT_NODES else None
        gp = start_node_process(node, cmd, self.env, self.log_dir / f'{node}.log', preexec)
        self.procs.append(gp)
        return gp

    def dead(self) -> list[NodeProcess]:
        """Return the processes that have exited."""
        return [p for p in self.procs if p.exited()]

    def wait(self, node: Any, subscribers: Mapping[str, int],
             publishers: Mapping[str, int] | None = None,
             timeout: float = STARTUP_TIMEOUT) -> None:
        """Wait for endpoint counts on the graph's topics (:func:`~.monitor.wait_graph`)."""
        wait_graph(node, self.topic, self.procs, self.log_dir, subscribers, publishers,
                   timeout)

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
        stop_in_groups([[p.proc for p in group] for group in groups], timeout)
        return {p.name: int(p.proc.returncode) for p in self.procs}


def make_graph(config: Path, bag: Path, domain_id: int, namespace: str = '',
               log_dir: Path | None = None, force_namespaced: bool = False) -> Graph:
    """Prepare a :class:`Graph`: environment, log directory, params file; no process yet."""
    log_dir = log_dir or bag.parent / f'{bag.name}_logs'
    log_dir.mkdir(parents=True, exist_ok=True)
    params_file = config
    if namespace.strip('/') or force_namespaced:
        params_file = namespaced_params_file(config, log_dir / 'params.yaml')
    return Graph(domain_id, namespace, bag, log_dir, node_env(domain_id), params_file)


def _start_recorder(graph: Graph, overrides: Mapping[str, Mapping[str, Any]],
                    storage: str) -> None:
    rec = dict(overrides.get('bag_recorder', {}))
    rec.setdefault('bag_path', str(graph.bag.resolve()))
    rec.setdefault('storage', storage)
    graph.start('bag_recorder', rec)


def launch(graph: Graph, overrides: Mapping[str, Mapping[str, Any]], monitor: Any,
           storage: str = 'mcap') -> None:
    """
    Start the four nodes in order: recorder, controller, reference publisher, robot.

    ``monitor``: an rclpy node on the graph's domain, used to watch the
    graph (subscriber and publisher counts). On any error (or Ctrl-C) the
    caller stops what was started with :meth:`Graph.stop`.
    """
    _start_recorder(graph, overrides, storage)
    graph.wait(monitor, {ifc.ODOM: 1, ifc.CONTROLLER_STATE: 1, ifc.REFERENCE: 1})
    graph.start('smc_controller', overrides.get('smc_controller', {}))
    if overrides.get('smc_controller', {}).get('managed'):
        activate_managed(monitor, graph.topic('smc_controller'))
    graph.start('reference_publisher', overrides.get('reference_publisher', {}))
    # the robot last: it makes time go; by then every reader of what it starts exists
    # (the controller reads the whole trajectory; the recorder also the point stream)
    graph.wait(monitor, {ifc.ODOM: 2, ifc.TRAJECTORY: 2, ifc.REFERENCE: 1},
               {ifc.TRAJECTORY: 1, ifc.REFERENCE: 1})
    time.sleep(MATCH_SETTLE)
    graph.start('sim_robot', overrides.get('sim_robot', {}))
    graph.wait(monitor, {ifc.WHEEL_TORQUES: 1}, {ifc.ODOM: 1})


def launch_fleet(graph: Graph, namespaces: Sequence[str],
                 overrides: Mapping[str, Mapping[str, Any]], monitor: Any,
                 storage: str = 'mcap', trajectories: Sequence[str] = ()) -> None:
    """
    Start the recorder, then one ``fleet`` process with every robot's nodes.

    The fleet creates its robots once its controllers hold their
    trajectories; each robot waits for its odometry readers (recorder,
    controller, reference publisher: ``start_subscribers``) before it steps.
    """
    _start_recorder(graph, overrides, storage)
    graph.wait(monitor, {f'/{ns}/{ifc.ODOM}': 1 for ns in namespaces})
    extra = fleet_params_file(overrides, namespaces, trajectories,
                              graph.log_dir / 'fleet_overrides.yaml')
    graph.start('fleet', {}, before=['--namespaces', ','.join(namespaces)],
                params_files=[extra])
    graph.wait(monitor, {}, {f'/{ns}/{ifc.ODOM}': 1 for ns in namespaces},
               timeout=STARTUP_TIMEOUT * 2)
