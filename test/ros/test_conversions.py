"""Message <-> core conversions."""

from __future__ import annotations

import math

from geometry_msgs.msg import Twist
from hypothesis import given, strategies as st
import pytest
from smc_tracker import interface as ifc
from smc_tracker.core.controllers import Command
from smc_tracker.core.model import yaw_roundtrip
from smc_tracker.core.references import Circle, Reference
from smc_tracker.core.trajectory import from_reference
from smc_tracker.errors import TrajectoryError
from smc_tracker.wire import decode, encode

# needs the ROS 2 message packages (no DDS traffic)
pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]

finite = st.floats(-1e3, 1e3, allow_nan=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)


@given(finite, finite, angle, finite, finite, st.integers(0, 10 ** 12))
def test_odometry_round_trip_uses_the_core_quaternion(
        x: float, y: float, th: float, v: float, w: float, ns: int) -> None:
    msg = encode.state_to_odom((x, y, th, v, w), ns, 'odom', 'base_link')
    stamp, state = decode.odom_to_state(msg)
    assert stamp == ns
    assert state == (x, y, yaw_roundtrip(th), v, w)   # bit-identical to the offline twin


@given(finite, finite, angle, finite, finite, finite, finite, st.integers(0, 10 ** 12))
def test_reference_round_trip(x: float, y: float, th: float, v: float, w: float, a: float,
                              al: float, ns: int) -> None:
    ref = Reference(1.25, x, y, th, v, w, a, al)
    stamp, back = decode.msg_to_reference(encode.reference_to_msg(ref, ns, 1_250_000_000))
    assert stamp == ns
    assert back == Reference(1.25, x, y, yaw_roundtrip(th), v, w, a, al)


def test_odometry_frames_and_covariance() -> None:
    m = encode.state_to_odom((1.0, 2.0, 0.5, 0.1, 0.2), 5, 'world', 'chassis', 0.01, 0.02)
    assert (m.header.frame_id, m.child_frame_id) == ('world', 'chassis')
    assert [m.pose.covariance[7 * i] for i in range(6)] == [0.01, 0.01, 1e6, 1e6, 1e6, 0.01]
    assert [m.twist.covariance[7 * i] for i in range(6)] == [0.02, 0.02, 1e6, 1e6, 1e6, 0.02]


@pytest.mark.parametrize('order', [('right', 'left'), ('left', 'right')])
def test_torques_follow_the_joint_order_and_carry_the_stamp(order: tuple[str, str]) -> None:
    msg = encode.torques_to_msg(1.5, -0.5, order, 123)
    assert list(msg.data) == ([1.5, -0.5] if order[0] == 'right' else [-0.5, 1.5])
    assert decode.msg_to_torques(msg, order) == (1.5, -0.5)
    assert decode.command_stamp(msg) == 123
    assert decode.command_stamp(encode.torques_to_msg(1.0, 1.0)) is None
    with pytest.raises(ValueError, match='2 values'):
        bad = encode.torques_to_msg(1.0, 1.0)
        bad.data = [1.0]
        decode.msg_to_torques(bad)


def test_twists() -> None:
    s = encode.velocity_to_twist_stamped(0.5, -0.25, 2_000_000_001, 'base')
    assert decode.twist_to_velocity(s) == (0.5, -0.25) and decode.command_stamp(s) == 2_000_000_001
    assert s.header.stamp.sec == 2 and s.header.stamp.nanosec == 1
    t = encode.velocity_to_twist(0.5, -0.25)
    assert isinstance(t, Twist) and decode.twist_to_velocity(t) == (0.5, -0.25)
    assert decode.command_stamp(t) is None


def test_controller_state_layout() -> None:
    cmd = Command(*[float(i) for i in range(len(Command._fields))])
    msg = encode.controller_state_msg(3.5, cmd, 7)
    assert msg.layout.dim[0].label.split(',') == list(ifc.CONTROLLER_STATE_FIELDS)
    back = decode.controller_state_from_msg(msg)
    assert back['t'] == 3.5 and back['status'] == 7.0
    shared = [k for k in Command._fields if k in ifc.CONTROLLER_STATE_FIELDS]
    # not t, status, brake, rejected, held, goal_reached, the five feedback values, time_scale
    assert len(shared) == len(ifc.CONTROLLER_STATE_FIELDS) - 12
    for k in shared:
        assert back[k] == getattr(cmd, k)
    assert back['brake'] == 0.0 and back['rejected'] == 0.0 and back['held'] == 0.0
    assert back['goal_reached'] == 0.0 and back['cross_track'] == 0.0
    assert decode.controller_state_from_msg(encode.controller_state_msg(
        3.5, cmd, 0, goal_reached=True))['goal_reached'] == 1.0


def test_time_conversions() -> None:
    assert decode.time_to_ns(encode.ns_to_time(3_000_000_007)) == 3_000_000_007
    assert decode.duration_to_ns(encode.ns_to_duration(-1_500_000_000)) == -1_500_000_000
    assert ifc.sec_to_ns(0.07) == 70_000_000 and ifc.ns_to_sec(70_000_000) == pytest.approx(0.07)
    with pytest.raises(ValueError, match='stamp'):
        encode.ns_to_time(-1)
    path = encode.path_msg([Reference(0.5, 1.0, 2.0, 0.0, 0, 0, 0, 0)], 1_000_000_000, 'map')
    assert decode.time_to_ns(path.poses[0].header.stamp) == 1_500_000_000


def test_trajectory_message_round_trip_and_bad_trajectories_are_named() -> None:
    st = from_reference(Circle(), 4.0, 0.1)
    msg = encode.trajectory_to_msg(st, 0, 'odom')
    start, frame, back = decode.msg_to_trajectory(msg, 1000)
    assert (start, frame, len(back.points)) == (0, 'odom', len(st.points))
    assert back.sample(1.234).x == pytest.approx(st.sample(1.234).x, abs=1e-12)
    with pytest.raises(TrajectoryError, match='more than max_trajectory_points = 10'):
        decode.msg_to_trajectory(msg, 10)
    empty = encode.trajectory_to_msg(st, 0)
    empty.points = []
    with pytest.raises(TrajectoryError, match='empty'):
        decode.msg_to_trajectory(empty)
    bad = encode.trajectory_to_msg(st, 0)
    bad.points[3].time_from_start = bad.points[2].time_from_start
    with pytest.raises(TrajectoryError, match=r'points\[3\].time_from_start = 0.2 s is not after'):
        decode.msg_to_trajectory(bad)
    nan = encode.trajectory_to_msg(st, 0)
    nan.points[5].transforms[0].translation.y = math.nan
    with pytest.raises(TrajectoryError, match=r'points\[5\]: translation\[1\] = nan'):
        decode.msg_to_trajectory(nan)
