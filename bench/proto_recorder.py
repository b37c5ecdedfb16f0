"""
Baseline ``bag_recorder`` for the recorder benchmark only (not installed, not a node file).

:class:`smc_tracker.ros.recorder_node.RecorderNode` unchanged, spun by the
executor ``SMC_PROTO_EXECUTOR`` names: ``single`` (a SingleThreadedExecutor,
as the node's ``main`` did before it moved to the EventsExecutor; the
benchmark's baseline) or ``events`` (``rclpy.experimental.EventsExecutor``,
with ``spin_once``; SIGINT / SIGTERM set a flag that ends the loop, then the
bag is closed as the node's ``main`` does).

Run: ``python bench/proto_recorder.py --ros-args -p bag_path:=bags/proto -p topics:="['odom']"``.
"""

from __future__ import annotations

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


def main(args: list[str] | None = None) -> int:
    """Run the recorder with the chosen executor until SIGINT; the bag is always closed."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    # a flag, not the node's KeyboardInterrupt: an exception raised inside a callback that
    # the EventsExecutor (C++) runs does not leave spin_once
    stop = [False]

    def on_signal(signum: int, frame: Any) -> None:
        stop[0] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    if os.environ.get('SMC_PROTO_EXECUTOR', 'single') == 'events':
        from rclpy.experimental import EventsExecutor
        executor: Any = EventsExecutor()
    else:
        executor = SingleThreadedExecutor()
    node = None
    try:
        node = rn.RecorderNode()
        executor.add_node(node)
        while rclpy.ok() and not stop[0]:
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
