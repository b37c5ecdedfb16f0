"""
The Jazzy ``main()`` pattern shared by the nodes and the fleet: start, stop on a signal, exit.

:func:`run_process` is a process's one start and exit protocol (rclpy
initialised without its signal handlers, SIGINT / SIGTERM only set a flag,
then every node's ``on_shutdown``, the readers' acknowledgements, the nodes
destroyed); :func:`run_node` runs one node in it, ``ros/fleet.py`` many.
"""

from __future__ import annotations

import signal
import sys
import time
from types import FrameType
from typing import Any, Callable, Iterable, Sequence

import rclpy
from rclpy.duration import Duration
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from smc_tracker.ros.params import set_process_args, StartupError

__all__ = ['ACK_WAIT', 'ACK_WAIT_LOCKSTEP', 'DRAIN_MAX', 'DRAIN_QUIET', 'Process', 'StopRequest',
           'ack_budget', 'close_nodes', 'drain', 'help_text', 'log_lines', 'run_node',
           'run_process', 'wait_for_acks', 'wants_help']


class StopRequest:
    """
    SIGINT / SIGTERM handler that only sets a flag.

    Raising KeyboardInterrupt from the handler (as rclpy's default does) can
    land inside a C++ call of the executor (``take_message``) and surface as a
    TypeError instead, which made a node exit with code 1 at shutdown. A
    process's spin loop checks the flag between short waits instead.
    """

    def __init__(self) -> None:
        """No stop requested yet."""
        self.requested = False

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        """Handle the signal ``signum``: request the stop."""
        self.requested = True


_WAIT = 0.05  # [s] longest wait of one spin_once: the latency of a Ctrl-C
# [s] at exit, at most this long in all for the readers to acknowledge what the node
# published: a process that exits drops the reliable messages a slow reader has not yet
# acknowledged (a lockstep run's bag on a loaded machine lost its last 10 odometry messages so)
ACK_WAIT = 2.0
# [s] the same in lockstep, where nothing may be lost. A reader that got little CPU can take
# longer (a sample it missed is resent after the writer's next heartbeat, every 3 s by Fast
# DDS's default: a likely cause, not measured apart). Measured: 3000 messages to a reader
# at nice 10 beside two busy loops were acknowledged after 0.4 to 5.9 s (6 runs); with 2 s,
# a lockstep bag on a loaded machine held 1574 odometry messages for at least 1700 steps.
# Below launcher.processes.STOP_TIMEOUT (10 s), after which a node is sent SIGTERM
ACK_WAIT_LOCKSTEP = 8.0
DRAIN_QUIET = 0.2   # [s] drain: a backlog is taken until none came for this long
# [s] drain: at most this long in all (a backlog of thousands of messages is written in well
# under a second; publishers that keep publishing, a real robot's, end it here)
DRAIN_MAX = 3.0
# [s] drain once no recorded topic has a publisher left (the graph stopped before the
# recorder): what is queued is all there is, taken until quiet; this bounds only a stall
DRAIN_MAX_NO_SOURCE = 60.0


def log_lines(logger: Any, lines: list[tuple[str, str]]) -> None:
    """
    Log a loop's (level, text) lines and clear them.

    One call site per severity: rclpy's logger refuses a call site whose
    severity changes between calls ("Logger severity cannot be changed").
    """
    for level, text in lines:
        if level == 'error':
            logger.error(text)
        elif level == 'warning':
            logger.warning(text)
        else:
            logger.info(text)
    lines.clear()


def ack_budget(nodes: Iterable[Node]) -> float:
    """Return the exit's wait for acknowledgements [s]: longer if any node runs in lockstep."""
    lockstep = any(bool(getattr(node, 'lockstep', False)) for node in nodes)
    return ACK_WAIT_LOCKSTEP if lockstep else ACK_WAIT


def wait_for_acks(nodes: Sequence[Node], budget: float | None = None) -> bool:
    """
    Wait until every reliable reader acknowledged all the nodes' publishers sent.

    At most ``budget`` [s] (default :func:`ack_budget`) over all publishers of
    all ``nodes`` (a process's nodes: one, or a fleet's); returns False if the
    time ran out first (a reader that stopped answering: a killed process stays
    matched until its lease ends). Best-effort publishers return at once.
    """
    end = time.monotonic() + (ack_budget(nodes) if budget is None else budget)
    for pub in [p for node in nodes for p in node.publishers]:
        left = end - time.monotonic()
        if left <= 0.0:
            return False
        try:
            if not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                return False
        except RuntimeError:   # RCLError: the publisher is already invalid; nothing to wait for
            continue
    return True


def drain(executor: Executor, taken: Callable[[], int], quiet: float = DRAIN_QUIET,
          most: float = DRAIN_MAX, ok: Callable[[], bool] = rclpy.ok,
          sources: Callable[[], bool] = lambda: True,
          most_no_source: float = DRAIN_MAX_NO_SOURCE,
          clock: Callable[[], float] = time.monotonic) -> None:
    """
    Spin until no message was taken for ``quiet`` [s] (at most ``most`` [s] in all).

    ``taken()`` counts the messages the node has taken so far. After a stop
    request the graph's own publishers have stopped (the recorder is stopped
    last), so what is left is the backlog in the readers' histories: a fixed
    number of spins left the end of a long backlog behind (a busy recorder).
    Publishers that never stop (a real robot's odometry) end it at ``most``.
    ``sources()`` says whether any publisher is still matched: once none is,
    nothing new can come, and the backlog is taken whole, to quiet (at most
    ``most_no_source`` [s]); a starved recorder takes longer than ``most``.
    Every time is read from ``clock`` [s].
    """
    start = last_change = clock()
    last = taken()
    gone = False   # no publisher left: asked once, at the limit (publishers do not come back)
    while ok():
        executor.spin_once(timeout_sec=0.01)
        now = clock()
        n = taken()
        if n != last:
            last, last_change = n, now
        if now - last_change >= quiet:
            return
        if now - start >= most:
            gone = gone or not sources()
            if not gone or now - start >= most_no_source:
                return


def wants_help(args: Sequence[str]) -> bool:
    """Whether the command line asks for help: ``-h`` or ``--help`` outside ``--ros-args``."""
    in_ros = False
    for a in list(args)[1:]:   # args[0]: the program
        if a == '--ros-args':
            in_ros = True
        elif a == '--' and in_ros:
            in_ros = False
        elif not in_ros and a in ('-h', '--help'):
            return True
    return False


def help_text(name: str, summary: str = '') -> str:
    """Return the ``--help`` text of the node ``name``: usage, ROS arguments, parameters."""
    from smc_tracker.params import SCHEMAS
    lines = [f'usage: ros2 run smc_tracker {name} [-h] [--ros-args [-p NAME:=VALUE] '
             '[--params-file FILE] [-r FROM:=TO] ...]', '']
    if summary:
        lines += [summary, '']
    lines += ['options:', '  -h, --help  show this help and exit', '',
              'ROS arguments (after --ros-args): -p name:=value, --params-file FILE, '
              '-r topic:=new_topic, -r __ns:=/namespace, --log-level LEVEL', '']
    specs = SCHEMAS.get(name, ())
    if specs:
        lines.append(f'parameters of {name} (type, default; docs/parameters.md):')
        for spec in specs:
            ro = ', read-only' if spec.read_only else ''
            lines.append(f'  {spec.name} ({spec.ptype}{ro}, default {spec.default!r}): '
                         f'{spec.full_description()}')
    return '\n'.join(lines) + '\n'


class Process:
    """A process's nodes from start to exit: its stop request, its nodes, their executor."""

    def __init__(self) -> None:
        """No stop requested, no node yet."""
        self.stop = StopRequest()
        self.nodes: list[Node] = []               # closed at exit, in this order
        self.executor: Executor | None = None     # set: the nodes are removed from it at exit


def close_nodes(nodes: Sequence[Node], name: str, executor: Executor | None = None) -> None:
    """
    Exit ``nodes``: each one's ``on_shutdown``, the readers' acknowledgements, destroyed.

    While the context is valid every node's ``on_shutdown()`` (if it has one;
    the controller publishes its final stop there) runs, a failure reported
    under the process ``name``, and nothing published is lost by the exit: a
    slow reader acknowledges it (:func:`wait_for_acks`). Then each node leaves
    ``executor`` (if given) and is destroyed.
    """
    for node in nodes:
        hook = getattr(node, 'on_shutdown', None)
        if hook is not None and rclpy.ok():
            try:
                hook()
            except Exception as exc:  # noqa: BLE001 (report, still exit cleanly)
                print(f'[{name}] {node.get_fully_qualified_name()}: shutdown hook failed: '
                      f'{exc}', file=sys.stderr, flush=True)
    if rclpy.ok():
        wait_for_acks(nodes)
    for node in nodes:
        if executor is not None:
            executor.remove_node(node)
        node.destroy_node()


def run_process(name: str, args: Sequence[str] | None, serve: Callable[[Process], None]) -> int:
    """
    Init rclpy, ``serve`` the process until a stop, close its nodes; return the exit code.

    ``serve`` creates the nodes (into the :class:`Process` it is given) and
    spins them until ``process.stop.requested`` or ``rclpy.ok()`` fails.
    SIGINT and SIGTERM are handled alike: the spin loop ends while the context
    is still valid, so :func:`close_nodes` can still publish. A
    :class:`StartupError` (invalid parameters) or a params file rcl cannot
    parse (malformed YAML) prints its message and gives exit code 2. The
    arguments are kept for :func:`smc_tracker.ros.params.check_overrides`
    (which section of which ``--params-file`` gave a value).
    """
    set_process_args(args)
    try:
        rclpy.init(args=list(args) if args is not None else None,
                   signal_handler_options=SignalHandlerOptions.NO)
    except RuntimeError as exc:   # RCLError: a malformed --params-file or bad --ros-args
        print(f'[{name}] error: cannot start: {exc}', file=sys.stderr, flush=True)
        return 2
    process = Process()
    signal.signal(signal.SIGINT, process.stop)
    signal.signal(signal.SIGTERM, process.stop)
    code = 0
    try:
        serve(process)
    except StartupError as exc:
        print(f'[{name}] error: {exc}', file=sys.stderr, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        # a second signal during the final publication must not skip the clean-up
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        close_nodes(process.nodes, name, process.executor)
        rclpy.try_shutdown()
    return code


def run_node(factory: Callable[[], Node], name: str, args: Sequence[str] | None = None) -> int:
    """
    Run the node ``factory`` builds in :func:`run_process` until a stop; return the exit code.

    The node spins on an ``EventsExecutor``; a node that must not lose what
    is already on its way (the recorder: ``messages_taken``) takes the
    messages still queued before it stops (:func:`drain`). ``-h`` or
    ``--help`` (outside ``--ros-args``) prints :func:`help_text` and returns 0.
    """
    argv = list(args) if args is not None else list(sys.argv)
    if wants_help(argv):   # print and exit 0 without starting anything
        doc = (getattr(factory, '__doc__', None) or '').strip().splitlines()
        sys.stdout.write(help_text(name, doc[0] if doc else ''))
        sys.stdout.flush()
        return 0

    def serve(process: Process) -> None:
        node = factory()
        process.nodes.append(node)
        executor = EventsExecutor()
        executor.add_node(node)
        while not process.stop.requested and rclpy.ok():
            executor.spin_once(timeout_sec=_WAIT)
        taken = getattr(node, 'messages_taken', None)
        if taken is not None:
            drain(executor, taken, sources=getattr(node, 'has_publishers', lambda: True))
        executor.remove_node(node)

    return run_process(name, args, serve)
