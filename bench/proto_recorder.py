"""
Prototype of ``bag_recorder`` for the recorder benchmark only (not installed, not a node file).

:class:`smc_tracker.ros.recorder_node.RecorderNode` unchanged, spun by the
executor ``SMC_PROTO_EXECUTOR`` names: ``single`` (a SingleThreadedExecutor,
as the node's ``main``) or ``events`` (``rclpy.experimental.EventsExecutor``,
with ``spin_once``). With ``SMC_PROTO_RECV_STAMP=1`` the callback takes the
message info and writes the middleware receive time instead of calling
``get_clock().now()``.

Run: ``python bench/proto_recorder.py --ros-args -p bag_path:=/tmp/b -p topics:="['odom']"``.
"""

from __future__ import annotations

from functools import partial
import os
from pathlib import Path
import signal
import sys
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import rclpy  # noqa: E402
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor  # noqa: E402
from rclpy.signals import SignalHandlerOptions  # noqa: E402
from smc_tracker.ros import recorder_node as rn  # noqa: E402

__all__ = ['main']


def _on_message_info(node: Any, topic: str, data: bytes, info: Any) -> None:
    with rn._CRITICAL:
        node.sink.write(topic, int(info['received_timestamp']), data)


def main(args: list[str] | None = None) -> int:
    """Run the recorder with the chosen executor until SIGINT; the bag is always closed."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, rn._CRITICAL.handler)
    signal.signal(signal.SIGTERM, rn._CRITICAL.handler)
    if os.environ.get('SMC_PROTO_EXECUTOR', 'single') == 'events':
        from rclpy.experimental import EventsExecutor
        executor: Any = EventsExecutor()
    else:
        executor = SingleThreadedExecutor()
    node = None
    try:
        node = rn.RecorderNode()
        if os.environ.get('SMC_PROTO_RECV_STAMP') == '1':
            for sub, topic in zip(node._subs, node.resolved):
                sub.callback = partial(_on_message_info, node, topic)
        executor.add_node(node)
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
