"""
A private rclpy context and node for watching a graph: the launcher's eye on its run.

The launcher (:mod:`.monitor`'s node, :mod:`.system`'s look for a free
domain), the tests (``test/support/ros_helpers.py``) and the benchmarks
(``bench/ros_common.py``) need an in-process node on a domain of their own,
spun by hand between checks; :class:`GraphProbe` is that node, and a context
manager that shuts it down.
Discovery stays on this machine (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``).
"""

from __future__ import annotations

import os
from typing import Any, TypeVar

__all__ = ['GraphProbe']

P = TypeVar('P', bound='GraphProbe')


class GraphProbe:
    """
    An rclpy context + node + executor on ``domain_id``.

    The executor is rclpy's ``SingleThreadedExecutor``, or with ``events`` its
    ``EventsExecutor`` (the nodes' own; it waits for events in C++: the probe of a
    13 s circle run of the tests took 2.3 s of CPU with it, 4.2 s without).
    """

    def __init__(self, domain_id: int, name: str, events: bool = False,
                 **node_kwargs: Any) -> None:
        """Create the context and the node (localhost discovery)."""
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import Executor, SingleThreadedExecutor
        from rclpy.experimental import EventsExecutor
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context, **node_kwargs)
        self.executor: Executor = (EventsExecutor if events else SingleThreadedExecutor)(
            context=self.context)
        self.executor.add_node(self.node)

    def __enter__(self: P) -> P:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Destroy the node and shut the context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()

    def spin_once(self, timeout: float = 0.02) -> None:
        """Process pending callbacks for up to ``timeout`` [s]."""
        self.executor.spin_once(timeout_sec=timeout)
