"""
A private rclpy context and node for watching a graph from a test or a benchmark.

Tests (``test/ros_helpers.py``) and benchmarks (``bench/ros_common.py``) both
need an in-process node on a domain of their own, spun by hand between checks;
:class:`GraphProbe` is that node, and a context manager that shuts it down.
Discovery stays on this machine (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``).
"""

from __future__ import annotations

import os
from typing import Any, TypeVar

__all__ = ['GraphProbe']

P = TypeVar('P', bound='GraphProbe')


class GraphProbe:
    """An rclpy context + node + single-threaded executor on ``domain_id``."""

    def __init__(self, domain_id: int, name: str, **node_kwargs: Any) -> None:
        """Create the context and the node (localhost discovery)."""
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context, **node_kwargs)
        self.executor = SingleThreadedExecutor(context=self.context)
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
