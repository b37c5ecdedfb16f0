"""The independent test robot (test/support/independent_unicycle.py) integrates what it is told."""

from __future__ import annotations

import math

from independent_unicycle import _arc, UnicycleThread
import pytest
from ros_helpers import claim_domain, TestGraph, wait_for


def test_arc_is_the_exact_unicycle_motion() -> None:
    # a quarter circle of radius 2 m at 1 m/s ends at (2, 2) heading pi/2
    x, y, th = _arc(0.0, 0.0, 0.0, 1.0, 0.5, math.pi)
    assert (x, y, th) == pytest.approx((2.0, 2.0, math.pi / 2), abs=1e-12)
    # and the straight-line branch
    assert _arc(1.0, 1.0, math.pi / 2, 2.0, 0.0, 0.5) == pytest.approx((1.0, 2.0, math.pi / 2))


@pytest.mark.ros
@pytest.mark.load_tolerant   # the pose reached, not when: no rate, no wall-clock bound
def test_robot_follows_cmd_vel_in_real_time() -> None:
    """
    On its timer the robot integrates the last command (Twist; TwistStamped: the lockstep test).

    ``command_timeout`` 0 (never): a command that arrives late under load does not stop
    it. Its rate is a measurement: bench/bench_realtime_figures.py (unicycle_rate).
    """
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    with claim_domain() as dom, UnicycleThread(dom, stamped=False,
                                               command_timeout=0.0) as robot, \
            TestGraph(dom) as g:
        odom = g.subscribe('odom', Odometry)
        pub = g.node.create_publisher(Twist, 'cmd_vel', 10)
        assert wait_for(lambda: pub.get_subscription_count() > 0, 60.0, g.spin_once)
        g.wait_for_messages('odom', 5, 60.0)
        odom.clear()
        cmd = Twist()
        cmd.linear.x, cmd.angular.z = 1.0, 0.5
        pub.publish(cmd)

        def far() -> bool:
            p = odom[-1].pose.pose.position if odom else None
            return p is not None and math.hypot(p.x, p.y) > 1.0
        assert wait_for(far, 120.0, g.spin_once), 'the robot did not move 1 m'
        assert robot.robot.commands == 1
        stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in odom]
        assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
        last = odom[-1]
        assert last.twist.twist.linear.x == 1.0 and last.twist.twist.angular.z == 0.5
        # the robot moved along an arc of radius 2 m around (0, 2)
        for m in odom:
            p = m.pose.pose.position
            assert math.hypot(p.x, p.y - 2.0) == pytest.approx(2.0, abs=1e-9), (p.x, p.y)


@pytest.mark.ros
@pytest.mark.load_tolerant   # simulated time: counts and values, no timing
@pytest.mark.parametrize('stamped', [True, False], ids=['TwistStamped', 'Twist'])
def test_lockstep_robot_steps_once_per_answered_odometry(stamped: bool) -> None:
    from geometry_msgs.msg import Twist, TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    steps, rate = 20, 50.0
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    with claim_domain() as dom, UnicycleThread(dom, stamped=stamped, rate=rate,
                                               lockstep=True, subscribers=1, steps=steps,
                                               command_timeout=0.0) as robot, \
            TestGraph(dom) as g:
        clocks = g.subscribe('/clock', Clock, qos)
        pub = g.node.create_publisher(TwistStamped if stamped else Twist, 'cmd_vel', qos)
        assert wait_for(lambda: pub.get_subscription_count() > 0, 60.0, g.spin_once)
        odom: list = []

        def answer(msg: Odometry) -> None:
            odom.append(msg)
            cmd = Twist()
            cmd.linear.x, cmd.angular.z = 1.0, 0.5
            if stamped:
                if len(odom) == 1:   # a command answering another stamp moves nothing
                    wrong = TwistStamped()   # (0, 0): a step on it would show
                    wrong.header.stamp.sec, wrong.header.stamp.nanosec = 7, 0
                    pub.publish(wrong)
                pub.publish(TwistStamped(header=msg.header, twist=cmd))
            else:
                pub.publish(cmd)

        g.node.create_subscription(Odometry, 'odom', answer, qos)
        assert wait_for(lambda: len(odom) >= steps + 1, 60.0, g.spin_once), len(odom)
        g.spin_for(0.3)   # no step after the last
        stamps = sorted({m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec for m in odom})
        assert stamps == [k * 20_000_000 for k in range(steps + 1)]
        ticks = {c.clock.sec * 10 ** 9 + c.clock.nanosec for c in clocks}
        assert ticks == set(stamps)
        # 20 steps of 0.02 s at (1 m/s, 0.5 rad/s): the arc of 0.4 s, exactly
        x, y, th = _arc(0.0, 0.0, 0.0, 1.0, 0.5, 0.4)
        assert robot.robot.pose() == pytest.approx((x, y, th), abs=1e-12)
        last = odom[-1].pose.pose.position
        assert (last.x, last.y) == pytest.approx((x, y), abs=1e-12)
