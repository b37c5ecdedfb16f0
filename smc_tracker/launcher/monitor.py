"""
The launcher's own node on the graph: start-up waits, lifecycle transitions, the run's progress.

:class:`GraphMonitor` is a :class:`~smc_tracker.launcher.graph_probe.GraphProbe`
that reads ``reference_finished`` (the end of the run) and ``controller_state``
(the progress); :func:`wait_graph` waits for endpoint counts on the graph
while the node processes start, and :func:`activate_managed` configures and
activates a lifecycle controller.
"""

from __future__ import annotations

import functools
import math
import time
from typing import Any, Callable, Mapping, Sequence

from smc_tracker import interface as ifc
from smc_tracker.launcher.graph_probe import GraphProbe
from smc_tracker.launcher.processes import NodeProcess

__all__ = ['GraphMonitor', 'wait_graph', 'activate_managed', 'STARTUP_TIMEOUT']

STARTUP_TIMEOUT = 30.0   # [s] for a node to appear on the graph
POLL = 0.05              # [s] between two looks at the graph


class GraphMonitor(GraphProbe):
    """A probe on the run's domain: ``reference_finished`` and ``controller_state``."""

    def __init__(self, domain_id: int, name: str = 'smc_tracker_run_monitor') -> None:
        """Create the node on ``domain_id`` (localhost discovery); nothing watched yet."""
        super().__init__(domain_id, name, enable_rosout=False)
        self.finished = False
        self.state_count = 0
        self.t = math.nan
        self.t_first = math.nan
        self.pos_err = math.nan
        self._fields: tuple[str, ...] = ()
        self._pending: set[str] = set()

    def watch(self, prefixes: Sequence[str]) -> None:
        """
        Subscribe to ``<prefix>reference_finished`` and the first prefix's ``controller_state``.

        ``prefixes``: '/' or '/ns/' per robot; finished once every robot's
        reference is; the progress is the first robot's.
        """
        from smc_tracker.ros.qos import profile
        from std_msgs.msg import Bool, Float64MultiArray
        self._pending = set(prefixes)
        for pre in prefixes:
            self.node.create_subscription(
                Bool, f'{pre}{ifc.REFERENCE_FINISHED}',
                functools.partial(self._on_finished, pre=pre),
                profile(ifc.TOPIC_QOS[ifc.REFERENCE_FINISHED]))
        self.node.create_subscription(Float64MultiArray,
                                      f'{prefixes[0]}{ifc.CONTROLLER_STATE}',
                                      self._on_state, profile(ifc.TOPIC_QOS[ifc.CONTROLLER_STATE]))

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
            if float(row.get('status', ifc.STATUS_TRACKING)) != ifc.STATUS_TRACKING:
                return  # waiting / stale / stop rows carry the controller's clock, not a step
            self.state_count += 1
            self.t = float(row['t'])
            self.pos_err = math.hypot(float(row['xe']), float(row['ye']))
        except (KeyError, ValueError):
            return
        if math.isnan(self.t_first):
            self.t_first = self.t

    @property
    def elapsed(self) -> float:
        """Return the run time [s] from the first control step to the latest (0 before)."""
        return self.t - self.t_first if self.state_count else 0.0

    def spin_for(self, seconds: float) -> None:
        """Process callbacks for ``seconds`` [s]."""
        end = time.monotonic() + seconds
        while True:
            left = end - time.monotonic()
            if left <= 0:
                return
            self.spin_once(min(left, POLL))


def wait_graph(node: Any, topic: Callable[[str], str], procs: Sequence[NodeProcess],
               log_dir: Any, subscribers: Mapping[str, int],
               publishers: Mapping[str, int] | None = None,
               timeout: float = STARTUP_TIMEOUT) -> None:
    """
    Wait until the topics have at least these many subscribers / publishers.

    ``node``: an rclpy node on the graph's domain; ``topic``: a relative
    name to the full one. RuntimeError when a process of ``procs`` exits
    (with its log's end) or after ``timeout`` [s] (with the counts).
    """
    publishers = publishers or {}
    deadline = time.monotonic() + timeout
    while True:
        counts = {f'{t} subscribers': (node.count_subscribers(topic(t)), n)
                  for t, n in subscribers.items()}
        counts.update({f'{t} publishers': (node.count_publishers(topic(t)), n)
                       for t, n in publishers.items()})
        if all(have >= n for have, n in counts.values()):
            return
        for p in procs:
            if p.exited():
                msg = (f'node {p.name} exited with code {p.proc.returncode} during start-up; '
                       f'its log ({p.log}):\n{p.tail()}')
                raise RuntimeError(msg)
        if time.monotonic() > deadline:
            msg = (f'start-up timed out after {timeout} s waiting for (have, need) {counts}; '
                   f'logs in {log_dir}')
            raise RuntimeError(msg)
        time.sleep(POLL)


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
                node.executor.spin_once(timeout_sec=POLL)
            fut = client.call_async(ChangeState.Request(transition=Transition(id=tid)))
            while not fut.done():
                if time.monotonic() > end:
                    msg = f'{target}: {name} not answered within {timeout:g} s'
                    raise RuntimeError(msg)
                node.executor.spin_once(timeout_sec=POLL)
            if not fut.result().success:
                msg = f'{target}: the {name} transition failed'
                raise RuntimeError(msg)
    finally:
        node.destroy_client(client)
