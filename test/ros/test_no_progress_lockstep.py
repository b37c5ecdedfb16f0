"""
A robot held in place while tracking: no progress within progress.time + one period, a stop.

The controller runs in lockstep (one step per odometry stamp) in this process; the test is
the robot: it answers each command with the next odometry, stamps k dt, the pose frozen at
the start of a circle (wheels held). Everything asserted is in stamp time.
"""

from __future__ import annotations

import time
from typing import Any

from nav_msgs.msg import Odometry
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile
from smc_tracker import interface as ifc
from smc_tracker.core.references import Circle
from smc_tracker.core.trajectory import from_reference
from smc_tracker.wire import decode, encode
from std_msgs.msg import Bool, Float64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]   # lockstep: stamp time only

DT = 0.01   # [s]
NS = 1_000_000_000


def test_frozen_odometry_is_no_progress_and_a_stop(ros_domain: int) -> None:
    from smc_tracker.ros.controller_node import SmcController
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        node = SmcController(context=ctx, enable_rosout=False, parameter_overrides=[
            Parameter('lockstep', value=True), Parameter('dt', value=DT)])
        warnings: list[str] = []
        real_logger = node.get_logger()

        class _Log:
            def __getattr__(self, name: str) -> Any:
                return getattr(real_logger, name)

            def warning(self, text: str, **kw: Any) -> None:
                warnings.append(text)
        node.get_logger = lambda: _Log()   # type: ignore[method-assign]
        radius, limit = node.pm.flat['progress.radius'], node.pm.flat['progress.time']
        assert (radius, limit) == (0.5, 10.0)    # the defaults
        probe = rclpy.create_node('robot_probe', context=ctx, enable_rosout=False)
        deep = QoSProfile(depth=5000)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        cmds: list[Float64MultiArray] = []
        states: list[dict[str, float]] = []
        goal: list[bool] = []
        probe.create_subscription(Float64MultiArray, ifc.WHEEL_TORQUES, cmds.append, deep)
        probe.create_subscription(Float64MultiArray, ifc.CONTROLLER_STATE,
                                  lambda m: states.append(decode.controller_state_from_msg(m)),
                                  deep)
        probe.create_subscription(Bool, ifc.GOAL_REACHED, lambda m: goal.append(m.data),
                                  latched)
        odom_pub = probe.create_publisher(Odometry, ifc.ODOM, deep)
        traj_pub = probe.create_publisher(MultiDOFJointTrajectory, ifc.TRAJECTORY, latched)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(probe)

        def spin_until(cond: Any, timeout: float) -> bool:
            end = time.monotonic() + timeout
            while time.monotonic() < end and not cond():
                ex.spin_once(timeout_sec=0.01)
            return bool(cond())
        circle = Circle()
        traj_pub.publish(encode.trajectory_to_msg(from_reference(circle, circle.duration, 0.05),
                                                  0, 'odom'))
        assert spin_until(lambda: node.loop.seq == 1, 30.0)
        start = circle.sample(0.0)
        frozen = (start.x, start.y, start.theta, 0.0, 0.0)
        steps = int(round((limit + 1.0) / DT))
        for k in range(1, steps + 1):
            odom_pub.publish(encode.state_to_odom(frozen, k * int(DT * NS)))
            # each command answers its stamp; after the stops the controller is silent
            spin_until(lambda: len(states) >= k, 60.0)
        spin_until(lambda: False, 0.3)
        ex.shutdown()
        node.destroy_node()
        probe.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    states = [s for s in states if s['status'] != ifc.STATUS_WAITING]   # before the start
    assert len(states) == steps, (len(states), steps)     # one row per stamp
    assert [round(s['t'] / DT) for s in states] == list(range(1, steps + 1))
    status = [int(s['status']) for s in states]
    t = [s['t'] for s in states]
    first_track = status.index(ifc.STATUS_TRACKING)
    first_fail = status.index(ifc.STATUS_NO_PROGRESS)
    elapsed = t[first_fail] - t[first_track]
    # reported after progress.time (not before) and within progress.time + one period
    assert limit < elapsed <= limit + DT + 1e-9, elapsed
    assert all(s == ifc.STATUS_TRACKING for s in status[first_track:first_fail])
    assert all(s == ifc.STATUS_NO_PROGRESS for s in status[first_fail:])   # until a new one
    assert all(s['brake'] == 1.0 for s in states[first_fail:])
    # commanded to stop: the commands from the failure on are the zero braking command,
    # stop_repeats of them
    stamps = [decode.command_stamp(c) for c in cmds]
    fail_ns = int(round(t[first_fail] * NS))
    after = [c for c, s in zip(cmds, stamps) if s is not None and s >= fail_ns]
    assert len(after) == 3
    assert all(decode.command_brake(c) and list(c.data) == [0.0, 0.0] for c in after)
    assert [w for w in warnings if 'no progress' in w] == [warnings[-1]]   # logged once
    assert goal == [False]    # cleared at the start, never reached
