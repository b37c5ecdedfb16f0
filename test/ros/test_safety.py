"""Input validation, staleness and clock-jump logic (ros/safety.py) and the output guards."""

from __future__ import annotations

import math

from hypothesis import given, settings, strategies as st
from nav_msgs.msg import Odometry
import pytest
from smc_tracker import interface as ifc
from smc_tracker.core.controllers import Command
from smc_tracker.core.references import Reference
from smc_tracker.ros import safety
from smc_tracker.wire import decode, encode, outgoing

# needs the ROS 2 Python packages (rclpy, messages); DDS only on localhost
pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]

GOOD_Q = (0.0, 0.0, math.sin(0.3), math.cos(0.3))


def _odom(**kw: object) -> tuple:
    args = {'stamp_ns': 1, 'position': (1.0, 2.0, 0.0), 'quat': GOOD_Q,
            'linear': (0.5, 0.0, 0.0), 'angular': (0.0, 0.0, 0.1), 'covariance': [0.0] * 72}
    args.update(kw)
    return args  # type: ignore[return-value]


def test_valid_odometry_passes() -> None:
    safety.check_odometry(**_odom())


@pytest.mark.parametrize('field, value, words', [
    ('position', (math.nan, 0.0, 0.0), 'odom.pose.position[0]'),
    ('position', (0.0, math.inf, 0.0), 'odom.pose.position[1]'),
    ('position', (2e6, 0.0, 0.0), 'out of range'),
    ('quat', (0.0, 0.0, 0.0, 0.0), 'norm 0.0'),
    ('quat', (0.0, 0.0, 0.5, 0.5), 'unit quaternion'),
    ('quat', (0.0, 0.0, math.nan, 1.0), 'not finite'),
    ('linear', (1e4, 0.0, 0.0), 'odom.twist.linear[0]'),
    ('angular', (0.0, 0.0, -math.inf), 'odom.twist.angular[2]'),
    ('covariance', [math.nan] + [0.0] * 71, 'odom.covariance[0]'),
    ('stamp_ns', -5, 'negative'),
])
def test_bad_odometry_is_named(field: str, value: object, words: str) -> None:
    with pytest.raises(safety.InputError, match=words.replace('[', r'\[').replace(']', r'\]')):
        safety.check_odometry(**_odom(**{field: value}))


def test_bad_reference_is_named() -> None:
    ok = {'stamp_ns': 0, 'time_from_start': 1.0, 'position': (0.0, 0.0, 0.0), 'quat': GOOD_Q,
          'velocity': (1.0, 0.0), 'acceleration': (0.0, 0.0)}
    safety.check_reference(**ok)  # type: ignore[arg-type]
    for key, val, words in [('velocity', (math.nan, 0.0), 'reference.velocity'),
                            ('acceleration', (0.0, 1e9), 'reference.acceleration'),
                            ('quat', (0.0, 0.0, 0.0, 0.0), 'reference.rotation'),
                            ('time_from_start', math.inf, 'time_from_start')]:
        with pytest.raises(safety.InputError, match=words):
            safety.check_reference(**{**ok, key: val})  # type: ignore[arg-type]


def test_stamp_guard_clock_watch_freshness_latch() -> None:
    g = safety.StampGuard()
    assert g.accept(10) and g.accept(10) and g.accept(11)
    assert not g.accept(5) and g.last == 11          # backwards: rejected, last kept
    g.reset()
    assert g.accept(5)
    c = safety.ClockWatch()
    assert not c.update(100) and not c.update(200) and c.update(50) and not c.update(60)
    f = safety.Freshness()
    assert not f.stale(10.0, 0.5)                     # never seen: waiting, not stale
    f.note(10.0)
    assert not f.stale(10.4, 0.5) and f.stale(10.6, 0.5) and not f.stale(99.0, 0.0)
    latch = safety.EventLatch()
    assert [latch.enter(s) for s in (1, 1, 0, 0, 2, 2, 2, 0)] == [
        True, False, True, False, True, False, False, True]


def test_decide_status_order() -> None:
    d = safety.decide_status
    assert d(True, True, False, False, False) == ifc.STATUS_TRACKING
    assert d(False, True, False, False, False) == ifc.STATUS_WAITING
    assert d(True, True, False, True, False) == ifc.STATUS_REFERENCE_STALE
    assert d(True, True, True, True, False) == ifc.STATUS_ODOM_STALE
    assert d(True, True, True, True, True) == ifc.STATUS_INPUT_REJECTED
    assert sorted(safety.STATUS_TEXT) == list(range(9))   # 0 tracking ... 8 no progress


def test_outgoing_messages_refuse_non_finite_values() -> None:
    with pytest.raises(outgoing.NonFiniteError):
        encode.torques_to_msg(math.nan, 0.0)
    with pytest.raises(outgoing.NonFiniteError):
        encode.velocity_to_twist(0.0, math.inf)
    with pytest.raises(outgoing.NonFiniteError):
        encode.velocity_to_twist_stamped(math.nan, 0.0, 0)
    with pytest.raises(outgoing.NonFiniteError):
        encode.state_to_odom((0.0, math.nan, 0.0, 0.0, 0.0), 0)
    with pytest.raises(outgoing.NonFiniteError):
        encode.reference_to_msg(Reference(0.0, math.nan, 0, 0, 0, 0, 0, 0), 0, 0)
    cmd = Command(*[0.0] * len(Command._fields))._replace(s1=math.nan)
    with pytest.raises(outgoing.NonFiniteError):
        encode.controller_state_msg(0.0, cmd)
    stop = encode.torques_to_msg(0.0, 0.0, stamp_ns=7, brake=True)
    assert decode.command_brake(stop) and decode.command_stamp(stop) == 7
    assert not decode.command_brake(encode.torques_to_msg(1.0, 2.0, stamp_ns=7))
    s = decode.controller_state_from_msg(encode.stop_state_msg(1.5, ifc.STATUS_ODOM_STALE, 3))
    got = (s['status'], s['brake'], s['rejected'], s['t'], s['tau_r'])
    assert got == (2.0, 1.0, 3.0, 1.5, 0.0)


_any = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                 st.sampled_from([0.0, 1.0, -1.0, 1e300, -1e300, math.nan, math.inf]))


@settings(max_examples=300, deadline=None)
@given(st.lists(_any, min_size=13, max_size=13), st.integers(-2 ** 31, 2 ** 31 - 1))
def test_odom_to_state_returns_only_finite_states_or_raises(vals: list[float],
                                                            sec: int) -> None:
    m = Odometry()
    m.header.stamp.sec = sec
    p, q, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
    p.x, p.y, p.z, q.x, q.y, q.z, q.w = vals[:7]
    tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y, tw.angular.z = vals[7:]
    try:
        stamp, state = decode.odom_to_state(m)
    except safety.InputError:
        return
    assert stamp >= 0 and all(math.isfinite(c) for c in state)
    assert abs(math.sqrt(sum(c * c for c in vals[3:7])) - 1.0) <= 1e-3
