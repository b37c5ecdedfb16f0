"""The Jazzy ``main()`` pattern shared by the nodes."""

from __future__ import annotations

import sys
from typing import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from smc_tracker.ros.params import StartupError

__all__ = ['run_node']


def run_node(factory: Callable[[], Node], name: str, args: Sequence[str] | None = None) -> int:
    """
    Init rclpy, build the node, spin it until Ctrl-C or shutdown; return the exit code.

    A :class:`StartupError` (invalid parameters) prints its message and gives
    exit code 2.
    """
    rclpy.init(args=list(args) if args is not None else None)
    node: Node | None = None
    code = 0
    try:
        node = factory()
        rclpy.spin(node)
    except StartupError as exc:
        print(f'[{name}] error: {exc}', file=sys.stderr, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
