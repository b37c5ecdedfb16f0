"""
Many robots in one process (``fleet``): the rclpy form of ROS composition.

``ros2 run smc_tracker fleet --robots N [--ros-args --params-file FILE ...]``
hosts, for each of N namespaces (``/robot1`` ... ``/robotN``, or
``--namespaces a,b``), the nodes ``reference_publisher``, ``smc_controller``
and ``sim_robot`` (``--nodes`` picks a subset) in this one process, all on one
``EventsExecutor``. Each node is the same class as in its own process, made
with ``namespace=/<ns>``: its topics are the namespace's (``/robot1/odom``),
its parameters come from the ``--params-file`` sections matching its fully
qualified name (``/**/smc_controller`` for every robot, ``/robot2/sim_robot``
for one), and its parameter services are its own (``ros2 param set
/robot2/smc_controller law sign``). The ROS arguments apply to every node, so
a ``-r __ns:=`` remap or a ``-p`` that is not a parameter of every node is
refused: per-node values go in the file.

Start: the simulated robots are created once every controller of the process
holds a trajectory (at most ``--start-timeout`` s), so each robot's first
odometry finds its controller ready; a controller whose reference publisher
starts at the first odometry (its trajectory goes out then) is not waited
for. SIGINT / SIGTERM end the spin; every node's ``on_shutdown`` runs (the
controllers' final stops), then the nodes are destroyed. Exit code 2 on
invalid parameters (the node's message names them).
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from typing import Any, Callable, Sequence

from smc_tracker.errors import BadInputError

__all__ = ['NODE_CLASSES', 'parse_args', 'namespaces_of', 'Fleet', 'main']

# node name -> 'module:Class', in creation order (the robot last)
NODE_CLASSES = {
    'reference_publisher': 'smc_tracker.ros.reference_node:ReferencePublisher',
    'smc_controller': 'smc_tracker.ros.controller_node:SmcController',
    'sim_robot': 'smc_tracker.ros.robot_node:SimRobot',
}
_NS_TOKEN = re.compile(r'[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*')
_WAIT = 0.05  # [s] longest wait of one spin_once: the latency of a Ctrl-C


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    """Parse the fleet's own options (``argv`` without the ROS arguments)."""
    parser = argparse.ArgumentParser(prog='fleet', description=__doc__.split('\n\n')[0])
    parser.add_argument('--robots', type=int, default=1, metavar='N',
                        help='number of robots (namespaces PREFIX1 ... PREFIXN), default 1')
    parser.add_argument('--prefix', default='robot', help='namespace prefix (default robot)')
    parser.add_argument('--namespaces', default='', metavar='NS,NS',
                        help='explicit namespaces instead of --robots / --prefix')
    parser.add_argument('--nodes', default=','.join(NODE_CLASSES), metavar='NODE,NODE',
                        help=f'nodes per robot (default {",".join(NODE_CLASSES)})')
    parser.add_argument('--start-timeout', type=float, default=10.0, metavar='S',
                        help='create the robots after at most this long without every '
                             'controller holding a trajectory [s] (default 10)')
    return parser.parse_args(list(argv))


def namespaces_of(args: argparse.Namespace) -> list[str]:
    """Return the robots' namespaces (absolute), checked; BadInputError names the bad one."""
    if args.namespaces:
        names = [n.strip().strip('/') for n in args.namespaces.split(',')]
    else:
        if not 1 <= args.robots <= 1000:
            msg = f'--robots must be in [1, 1000], got {args.robots}'
            raise BadInputError(msg)
        names = [f'{args.prefix.strip("/")}{i}' for i in range(1, args.robots + 1)]
    for n in names:
        if not _NS_TOKEN.fullmatch(n):
            msg = (f'namespace {n!r} is not a valid ROS namespace (letters, digits, _ and /, '
                   'not starting with a digit)')
            raise BadInputError(msg)
    if len(set(names)) != len(names):
        msg = f'--namespaces: a namespace is listed twice: {",".join(names)}'
        raise BadInputError(msg)
    return [f'/{n}' for n in names]


def _node_names(text: str) -> list[str]:
    names = [n.strip() for n in text.split(',') if n.strip()]
    bad = [n for n in names if n not in NODE_CLASSES]
    if bad or not names:
        msg = (f'--nodes: unknown node {bad[0]!r}' if bad else '--nodes: empty') + (
            f'; valid: {", ".join(NODE_CLASSES)}')
        raise BadInputError(msg)
    return [n for n in NODE_CLASSES if n in names]   # the robot last


def _factory(name: str) -> Callable[..., Any]:
    import importlib
    module, cls = NODE_CLASSES[name].split(':')
    return getattr(importlib.import_module(module), cls)


class Fleet:
    """The nodes of N robots on one executor (rclpy must be initialised)."""

    def __init__(self, namespaces: Sequence[str], nodes: Sequence[str],
                 context: Any = None, start_timeout: float = 10.0) -> None:
        """Create every node but the robots (see :meth:`spin_once`, which adds them)."""
        from rclpy.experimental import EventsExecutor
        from rclpy.task import Future
        self._never = Future
        self.namespaces = list(namespaces)
        self.node_names = list(nodes)
        self.context = context
        self.executor = EventsExecutor(context=context) if context is not None else \
            EventsExecutor()
        self.nodes: list[Any] = []
        self.start_timeout = start_timeout
        self.created = time.monotonic()
        self.robots_pending = 'sim_robot' in self.node_names
        for ns in self.namespaces:
            for name in self.node_names:
                if name != 'sim_robot':
                    self._add(name, ns)
        if self.robots_pending and not self._controllers():
            self._add_robots()

    def _add(self, name: str, ns: str) -> Any:
        kwargs: dict[str, Any] = {'namespace': ns}
        if self.context is not None:
            kwargs['context'] = self.context
        node = _factory(name)(**kwargs)
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def _controllers(self) -> list[Any]:
        return [n for n in self.nodes if n.get_name() == 'smc_controller'
                and n.pm.flat['reference_input'] == 'trajectory']

    def _add_robots(self) -> None:
        self.robots_pending = False
        for ns in self.namespaces:
            self._add('sim_robot', ns)

    def ready(self) -> bool:
        """Whether every node exists (the robots are created once the controllers are ready)."""
        return not self.robots_pending

    def spin_once(self, timeout: float = _WAIT) -> None:
        """
        Dispatch every callback due within ``timeout`` [s]; create the robots once ready.

        The executor runs the events of the whole window in C++ (a future that
        never completes, with a time-out), not one event per call: at 16
        robots that is about 10,000 events a second that no longer return to
        Python in between.
        """
        self.executor.spin_until_future_complete(self._never(), timeout)
        if self.robots_pending:
            waited = time.monotonic() - self.created
            # a reference publisher that starts at the first odometry sends its trajectory then
            later = {n.get_namespace() for n in self.nodes
                     if getattr(n, 'waits_for_odometry', False)}
            if all(c.loop.trajs for c in self._controllers()
                   if c.get_namespace() not in later) or waited > self.start_timeout:
                if waited > self.start_timeout:
                    self.nodes[0].get_logger().warning(
                        f'fleet: not every controller has a trajectory after '
                        f'{self.start_timeout} s; starting the robots anyway')
                self._add_robots()

    def shutdown(self) -> None:
        """Run every node's ``on_shutdown`` (final stops), wait for the acks, destroy them."""
        from smc_tracker.ros.node_main import close_nodes
        close_nodes(self.nodes, 'fleet', self.executor)
        self.nodes.clear()


def main(args: list[str] | None = None) -> int:
    """Entry point of ``fleet``; returns the exit code (also as ``SystemExit``)."""
    code = run(sys.argv if args is None else args)
    raise SystemExit(code)


def run(argv: Sequence[str]) -> int:
    """
    Run the fleet on ``argv`` (program name first, as ``sys.argv``); return the exit code.

    Started, stopped and closed as one node is
    (:func:`smc_tracker.ros.node_main.run_process`): every node of the fleet
    is closed at exit.
    """
    import rclpy
    from rclpy.utilities import remove_ros_args
    from smc_tracker.ros.node_main import Process, run_process
    argv = list(argv)
    try:
        opts = parse_args(remove_ros_args(argv)[1:])
        namespaces = namespaces_of(opts)
        nodes = _node_names(opts.nodes)
    except (ValueError, RuntimeError) as exc:   # RCLInvalidROSArgsError: a bad --params-file
        print(f'[fleet] error: {exc}', file=sys.stderr, flush=True)
        return 2
    if any(a.startswith('__ns:=') or a.startswith('__node:=') for a in argv):
        print('[fleet] error: -r __ns:= / __node:= would rename every node of the fleet; '
              'use --namespaces', file=sys.stderr, flush=True)
        return 2

    def serve(process: Process) -> None:
        fleet = Fleet(namespaces, nodes, start_timeout=opts.start_timeout)
        process.nodes = fleet.nodes            # the robots join this list once created
        process.executor = fleet.executor
        fleet.nodes[0].get_logger().info(
            f'fleet: {len(namespaces)} robots ({", ".join(namespaces)}), nodes '
            f'{", ".join(nodes)}, one EventsExecutor')
        # rclpy.ok() (a lock and a C call) at most every _WAIT, not after every event: at
        # 16 robots there are about 10,000 events a second, and it took 8 % of the thread
        next_check = 0.0
        while not process.stop.requested:
            fleet.spin_once()
            now = time.monotonic()
            if now >= next_check:
                if not rclpy.ok():
                    break
                next_check = now + _WAIT

    return run_process('fleet', argv, serve)


if __name__ == '__main__':
    main()
