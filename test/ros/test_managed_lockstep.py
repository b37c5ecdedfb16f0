"""
managed: true over DDS on simulated time: a lifecycle controller moves nothing until active.

The controller (lockstep, in this process) is driven through its lifecycle services as a
lifecycle manager drives it (ChangeState, GetState); the test is the robot, answering each
command with the next odometry (stamps k dt, simulated time).
"""

from __future__ import annotations

import time
from typing import Any

from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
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
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]   # lockstep: stamps and counts

DT = 0.01
NS = 1_000_000_000


def test_managed_controller_lifecycle(ros_domain: int) -> None:
    from smc_tracker.ros.managed import make_controller, ManagedSmcController
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        node = make_controller(context=ctx, enable_rosout=False, parameter_overrides=[
            Parameter('managed', value=True), Parameter('lockstep', value=True),
            Parameter('dt', value=DT)])
        assert isinstance(node, ManagedSmcController)
        probe = rclpy.create_node('manager_probe', context=ctx, enable_rosout=False)
        deep = QoSProfile(depth=5000)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        cmds: list[Float64MultiArray] = []
        states: list[Float64MultiArray] = []
        probe.create_subscription(Float64MultiArray, ifc.WHEEL_TORQUES, cmds.append, deep)
        probe.create_subscription(Float64MultiArray, ifc.CONTROLLER_STATE, states.append, deep)
        odom_pub = probe.create_publisher(Odometry, ifc.ODOM, deep)
        traj_pub = probe.create_publisher(MultiDOFJointTrajectory, ifc.TRAJECTORY, latched)
        change = probe.create_client(ChangeState, '/smc_controller/change_state')
        get = probe.create_client(GetState, '/smc_controller/get_state')
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(probe)

        def spin_until(cond: Any, timeout: float) -> bool:
            end = time.monotonic() + timeout
            while time.monotonic() < end and not cond():
                ex.spin_once(timeout_sec=0.01)
            return bool(cond())

        def call(client: Any, req: Any) -> Any:
            assert client.wait_for_service(timeout_sec=60.0)
            fut = client.call_async(req)
            assert spin_until(fut.done, 60.0)
            return fut.result()

        def state() -> int:
            return int(call(get, GetState.Request()).current_state.id)

        def transition(tid: int) -> bool:
            return bool(call(change, ChangeState.Request(
                transition=Transition(id=tid))).success)
        stamp = [0]
        circle = Circle()
        start = circle.sample(0.0)

        def run(n: int, answered: bool) -> None:
            """Publish n odometry messages; wait for each answer if ``answered``."""
            for _ in range(n):
                stamp[0] += 1
                k = len(cmds)
                odom_pub.publish(encode.state_to_odom((start.x, start.y, start.theta, 0.0, 0.0),
                                                      stamp[0] * int(DT * NS)))
                if answered:
                    assert spin_until(lambda: len(cmds) > k, 60.0), stamp[0]
                else:
                    spin_until(lambda: False, 0.01)
            spin_until(lambda: False, 0.3)

        traj_pub.publish(encode.trajectory_to_msg(from_reference(circle, circle.duration, 0.05),
                                                  0, 'odom'))
        assert spin_until(lambda: node.loop.seq == 1, 60.0)   # kept while unconfigured
        assert state() == State.PRIMARY_STATE_UNCONFIGURED
        assert odom_pub.get_subscription_count() == 0          # nothing that steps it
        run(30, answered=False)
        assert cmds == [] and states == []                      # nothing published
        assert transition(Transition.TRANSITION_CONFIGURE)
        assert state() == State.PRIMARY_STATE_INACTIVE
        run(30, answered=False)
        assert cmds == [] and states == []
        assert transition(Transition.TRANSITION_ACTIVATE)
        assert state() == State.PRIMARY_STATE_ACTIVE
        assert spin_until(lambda: odom_pub.get_subscription_count() == 1, 60.0)
        run(50, answered=True)                                  # tracking: one per stamp
        assert len(cmds) == 50 and not any(decode.command_brake(c) for c in cmds)
        assert [decode.command_stamp(c) for c in cmds] == [
            k * int(DT * NS) for k in range(61, 111)]
        assert transition(Transition.TRANSITION_DEACTIVATE)
        assert state() == State.PRIMARY_STATE_INACTIVE
        spin_until(lambda: len(cmds) > 50, 5.0)
        run(30, answered=False)                                 # odometry goes unanswered
        assert len(cmds) == 51                                  # one zero command
        assert decode.command_brake(cmds[50]) and list(cmds[50].data) == [0.0, 0.0]
        assert spin_until(lambda: odom_pub.get_subscription_count() == 0, 60.0)
        n_states = len(states)
        assert transition(Transition.TRANSITION_ACTIVATE)
        assert spin_until(lambda: odom_pub.get_subscription_count() == 1, 60.0)
        run(20, answered=True)                                  # resumes
        assert len(cmds) == 71 and not any(decode.command_brake(c) for c in cmds[51:])
        assert len(states) > n_states
        assert transition(Transition.TRANSITION_ACTIVE_SHUTDOWN)
        assert state() == State.PRIMARY_STATE_FINALIZED
        spin_until(lambda: len(cmds) > 71, 5.0)
        assert len(cmds) == 72 and decode.command_brake(cmds[71])
        node.on_shutdown()                    # the process's exit: inactive, nothing more
        spin_until(lambda: False, 0.3)
        assert len(cmds) == 72
        ex.shutdown()
        node.destroy_node()
        probe.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_plain_controller_has_no_lifecycle(ros_domain: int) -> None:
    from smc_tracker.ros.controller_node import SmcController
    from smc_tracker.ros.managed import make_controller
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        node = make_controller(context=ctx, enable_rosout=False)
        assert type(node) is SmcController
        # the node's own services (the graph of a reused domain can still list another
        # test's lifecycle node of the same name)
        names = [srv.srv_name for srv in node.services]
        assert names and not any(n.endswith('/change_state') for n in names), names
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
