"""
Prototype of ``smc_controller`` for the ROS benchmarks only (not installed, not a node file).

It is :class:`smc_tracker.ros.controller_node.SmcController` unchanged, with
two switches read from the environment, so that a proposed change can be
measured against the node as it is:

- ``SMC_PROTO_TRIGGER``: ``timer`` (the node as it is: a control step on
  every tick of the ``dt`` timer, on the latest odometry) or ``odom`` (the
  proposed change: a control step on the arrival of each odometry message;
  the timer is removed);
- ``SMC_PROTO_EXECUTOR``: ``single`` (``rclpy.spin``, a
  SingleThreadedExecutor, as ``node_main.run_node``) or ``events``
  (``rclpy.experimental.EventsExecutor``, spun with ``spin_once``: its
  ``spin()`` busy-loops without running a callback with this node in rclpy
  7.1.6);
- ``SMC_PROTO_PROFILE=FILE``: run under cProfile and write the stats to FILE
  at exit (``pstats`` format);
- ``SMC_PROTO_NODE``: ``smc_controller`` (default), or ``sim_robot`` /
  ``reference_publisher``: that node's class unchanged, only spun by the
  chosen executor.

Run: ``python bench/proto_controller.py --ros-args --params-file config/smc_tracker.yaml``.
"""

from __future__ import annotations

import os
from pathlib import Path
import sys
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import rclpy  # noqa: E402
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor  # noqa: E402
from smc_tracker.ros.controller_node import SmcController  # noqa: E402
from smc_tracker.ros.params import StartupError  # noqa: E402

__all__ = ['ProtoController', 'main']


class ProtoController(SmcController):
    """``SmcController`` with the control step optionally driven by the odometry."""

    def __init__(self) -> None:
        super().__init__()
        self.trigger = os.environ.get('SMC_PROTO_TRIGGER', 'timer')
        if self.trigger == 'odom' and not self.lockstep:
            self.destroy_timer(self.timer)
        self.get_logger().info(f'prototype: trigger={self.trigger}')

    def _on_odom(self, msg: Any) -> None:
        super()._on_odom(msg)
        if self.trigger == 'odom' and not self.lockstep:
            self._tick()


def main(args: list[str] | None = None) -> int:
    """Spin the prototype with the executor chosen by ``SMC_PROTO_EXECUTOR``."""
    prof_path = os.environ.get('SMC_PROTO_PROFILE', '')
    prof = None
    if prof_path:
        import cProfile
        prof = cProfile.Profile()
    rclpy.init(args=args)
    kind = os.environ.get('SMC_PROTO_EXECUTOR', 'single')
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        executor: Any = EventsExecutor()
    else:
        executor = SingleThreadedExecutor()
    node: Any = None
    code = 0
    which = os.environ.get('SMC_PROTO_NODE', 'smc_controller')
    try:
        if which == 'sim_robot':
            from smc_tracker.ros.robot_node import SimRobot
            node = SimRobot()
        elif which == 'reference_publisher':
            from smc_tracker.ros.reference_node import ReferencePublisher
            node = ReferencePublisher()
        else:
            node = ProtoController()
        executor.add_node(node)
        if prof is not None:
            prof.enable()
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except StartupError as exc:
        print(f'[proto_controller] error: {exc}', file=sys.stderr, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if prof is not None:
            prof.disable()
            prof.dump_stats(prof_path)
        if node is not None:
            print(f'[proto_controller] {which} steps {getattr(node, "steps", "-")}', flush=True)
            hook = getattr(node, 'on_shutdown', None)
            if hook is not None and rclpy.ok():
                hook()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
