"""The serialized per-step messages (``wire.cdr``): rclpy's bytes (padding aside)."""

from __future__ import annotations

import math

from hypothesis import given, settings, strategies as st
import pytest
from smc_tracker.core.controllers import Command
from smc_tracker.core.references import Reference
from smc_tracker.ros.safety import InputError
from smc_tracker.wire import cdr, decode, encode, outgoing, received

# needs the ROS 2 message packages (no DDS traffic)
pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]

finite = st.floats(-1e3, 1e3, allow_nan=False)
anyfloat = st.floats(allow_nan=True, allow_infinity=True)
angle = st.floats(-math.pi, math.pi, allow_nan=False)
frame = st.text(st.characters(codec='utf-8', exclude_characters='\x00'), max_size=12)
stamp = st.integers(0, 2 ** 31 * 10 ** 9 - 1)


def _ser(msg: object) -> bytes:
    from rclpy.serialization import serialize_message
    return bytes(serialize_message(msg))


def _same(raw: bytes, msg: object) -> bool:
    """``raw`` is rclpy's serialization of ``msg`` but for the padding (garbage in rclpy's)."""
    from rclpy.serialization import deserialize_message
    return len(raw) == len(_ser(msg)) and deserialize_message(raw, type(msg)) == msg


@settings(max_examples=200, deadline=None)
@given(finite, finite, angle, finite, finite, stamp, frame, frame,
       st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_odometry_bytes_are_rclpys(x: float, y: float, th: float, v: float, w: float,
                                   ns: int, f1: str, f2: str, pv: float, tv: float) -> None:
    raw = cdr.odom_cdr((x, y, th, v, w), ns, f1, f2, pv, tv)
    msg = encode.state_to_odom((x, y, th, v, w), ns, f1, f2, pv, tv)
    assert _same(raw, msg)
    assert received.odom_from_cdr(raw) == (*decode.odom_to_state(msg), f1)
    assert cdr.odom_stamp_cdr(raw) == ns


def test_odometry_refusals_are_the_messages() -> None:
    with pytest.raises(outgoing.NonFiniteError):
        cdr.odom_cdr((0.0, math.nan, 0.0, 0.0, 0.0), 1)
    with pytest.raises(ValueError, match='>= 0'):
        cdr.odom_cdr((0.0, 0.0, 0.0, 0.0, 0.0), -1)


@settings(max_examples=100, deadline=None)
@given(st.lists(anyfloat, min_size=3, max_size=3), st.lists(anyfloat, min_size=4, max_size=4),
       st.lists(anyfloat, min_size=6, max_size=6), stamp)
def test_odometry_checks_as_the_message_path(pos: list[float], quat: list[float],
                                             twist: list[float], ns: int) -> None:
    from nav_msgs.msg import Odometry
    msg = Odometry()
    msg.header.stamp = encode.ns_to_time(ns)
    msg.header.frame_id = 'odom'
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    p.x, p.y, p.z = pos
    q.x, q.y, q.z, q.w = quat
    tw = msg.twist.twist
    tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y, tw.angular.z = twist
    raw = _ser(msg)
    try:
        want = (*decode.odom_to_state(msg), 'odom')
    except InputError as exc:
        with pytest.raises(InputError) as got:
            received.odom_from_cdr(raw)
        assert str(got.value).split(' = ')[0] == str(exc).split(' = ')[0]
    else:
        got_ = received.odom_from_cdr(raw)
        assert got_[0] == want[0] and got_[2] == want[2]
        assert all(a == b or (math.isnan(a) and math.isnan(b)) for a, b in zip(got_[1], want[1]))


def test_odometry_that_does_not_parse_is_refused() -> None:
    with pytest.raises(InputError):
        received.odom_from_cdr(b'\x00\x01\x00\x00\x01')
    good = cdr.odom_cdr((1.0, 2.0, 0.5, 0.0, 0.0), 7)
    with pytest.raises(InputError):
        received.odom_from_cdr(good[:100])


@settings(max_examples=100, deadline=None)
@given(finite, finite, st.one_of(st.none(), st.integers(0, 10 ** 19)), st.booleans(),
       st.sampled_from([('right', 'left'), ('left', 'right')]))
def test_torque_bytes_are_rclpys(r: float, left: float, ns: int | None, brake: bool,
                                 order: tuple[str, str]) -> None:
    raw = cdr.torques_cdr(r, left, order, ns, brake)
    msg = encode.torques_to_msg(r, left, order, ns, brake)
    assert _same(raw, msg)
    assert received.torques_from_cdr(raw, order) == (decode.msg_to_torques(msg, order),
                                                     decode.command_stamp(msg),
                                                     decode.command_brake(msg))


def test_foreign_torque_messages_read_as_the_message_path() -> None:
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    msg = Float64MultiArray()
    msg.data = [1.0, 2.0, 3.0]
    with pytest.raises(ValueError, match='2 values'):
        received.torques_from_cdr(_ser(msg))
    msg.data = [1.0, 2.0]           # ros2_control style: no layout at all
    assert received.torques_from_cdr(_ser(msg)) == ((1.0, 2.0), None, False)
    msg.layout.dim = [MultiArrayDimension(label='stamp_ns:x', size=1, stride=1),
                      MultiArrayDimension(label='brake', size=1, stride=1)]
    msg.layout.data_offset = 3
    assert received.torques_from_cdr(_ser(msg)) == ((1.0, 2.0), None, True)


def _command(vals: list[float]) -> Command:
    return Command(*vals[:len(Command._fields)])


@settings(max_examples=100, deadline=None)
@given(st.lists(finite, min_size=20, max_size=20), st.integers(0, 7), st.booleans(),
       st.integers(0, 10 ** 6), st.booleans(), st.booleans())
def test_controller_state_bytes_are_rclpys(vals: list[float], status: int, brake: bool,
                                           rejected: int, held: bool, none: bool) -> None:
    cmd = None if none else _command(vals)
    raw = cdr.controller_state_cdr(vals[0], cmd, status, brake, rejected, held)
    assert _same(raw, encode.controller_state_msg(vals[0], cmd, status, brake, rejected, held))


def test_controller_state_refuses_nan() -> None:
    with pytest.raises(outgoing.NonFiniteError):
        cdr.controller_state_cdr(math.nan, None)


@settings(max_examples=100, deadline=None)
@given(st.lists(finite, min_size=8, max_size=8), stamp, st.integers(-10 ** 12, 10 ** 12),
       frame, frame)
def test_reference_bytes_are_rclpys(vals: list[float], ns: int, from_start: int, f1: str,
                                    f2: str) -> None:
    ref = Reference(*vals)
    raw = cdr.reference_cdr(ref, ns, from_start, f1, f2)
    assert _same(raw, encode.reference_to_msg(ref, ns, from_start, f1, f2))


def test_reference_refuses_nan() -> None:
    with pytest.raises(outgoing.NonFiniteError):
        cdr.reference_cdr(Reference(0.0, math.inf, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 0, 0)
