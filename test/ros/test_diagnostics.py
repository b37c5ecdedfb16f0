"""smc_tracker.ros.diagnostics: levels from the loop's state, the rate meter (no DDS)."""

from __future__ import annotations

from builtin_interfaces.msg import Time
import pytest
from smc_tracker.ros.diagnostics import (diagnostic_array, DiagnosticLimits, ERROR,
                                         LEVEL_NAMES, loop_status, OK, RateMeter, STALE, WARN)

# needs the ROS 2 Python packages (rclpy, messages); DDS only on localhost
pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]


def _level(**kw: object) -> str:
    args: dict = {'status': 'tracking', 'input_ages': {'odom': 0.01, 'reference': 0.01}}
    args.update(kw)
    st = loop_status('smc_controller: control loop', '/robot1/smc_controller', **args)
    return LEVEL_NAMES[st.level]


def test_levels() -> None:
    assert _level() == 'OK'
    assert _level(input_ages={'odom': None, 'reference': 0.0}) == 'STALE'
    assert _level(input_ages={'odom': 0.2, 'reference': 0.0}) == 'WARN'
    assert _level(input_ages={'odom': 0.6, 'reference': 0.0}) == 'ERROR'
    assert _level(input_ages={'odom': float('nan')}) == 'ERROR'
    assert _level(tracking_error=0.49) == 'OK'
    assert _level(tracking_error=0.5) == 'WARN'
    assert _level(tracking_error=2.0) == 'ERROR'
    assert _level(tracking_error=float('inf')) == 'ERROR'
    assert _level(saturation=0.6) == 'WARN'
    assert _level(rate=99.0, nominal_rate=100.0) == 'OK'
    assert _level(rate=90.0, nominal_rate=100.0) == 'WARN'
    assert _level(rate=40.0, nominal_rate=100.0) == 'ERROR'
    assert _level(status='fault') == 'ERROR'
    # the worst wins; STALE above ERROR
    assert _level(input_ages={'odom': None}, tracking_error=5.0) == 'STALE'


def test_message_and_values() -> None:
    st = loop_status('smc_controller: control loop', 'hw', 'tracking',
                     {'odom': 0.7, 'reference': None}, tracking_error=0.8, saturation=0.25,
                     rate=97.0, nominal_rate=100.0, extra={'law': 'proposed'})
    assert st.level == STALE and st.name == 'smc_controller: control loop'
    assert st.hardware_id == 'hw'
    assert 'odom stale (0.7 s old)' in st.message and 'no reference received yet' in st.message
    assert 'tracking error 0.8 m' in st.message
    kv = {v.key: v.value for v in st.values}
    assert kv == {'status': 'tracking', 'odom age': '0.7 s', 'reference age': 'never',
                  'tracking error': '0.8 m', 'saturation': '25 %', 'rate': '97 Hz',
                  'nominal rate': '100 Hz', 'law': 'proposed'}
    ok = loop_status('n', 'hw', 'tracking', {'odom': 0.0})
    assert ok.level == OK and ok.message == 'tracking'


def test_custom_limits_and_bad_limits() -> None:
    lim = DiagnosticLimits(input_warn_age=1.0, input_error_age=2.0)
    st = loop_status('n', 'hw', 'tracking', {'odom': 0.6}, limits=lim)
    assert st.level == OK
    assert loop_status('n', 'hw', 'tracking', {'odom': 1.5}, limits=lim).level == WARN
    assert loop_status('n', 'hw', 'tracking', {'odom': 2.5}, limits=lim).level == ERROR
    with pytest.raises(ValueError, match='input_error_age'):
        DiagnosticLimits(input_warn_age=1.0, input_error_age=0.5)
    with pytest.raises(ValueError, match=r'tracking_warn must be finite and > 0, got -1\.0'):
        DiagnosticLimits(tracking_warn=-1.0)
    with pytest.raises(ValueError, match='rate_warn'):
        DiagnosticLimits(rate_warn=1.5)


def test_rate_meter() -> None:
    m = RateMeter(window=1.0)
    assert m.rate(0.0) is None
    for k in range(250):
        m.tick(0.01 * k)           # 100 Hz for 2.5 s
    assert m.rate(2.5) == pytest.approx(100.0, abs=1.0)
    assert m.rate(3.0) == pytest.approx(50.0, abs=1.0)   # stopped at 2.49 s
    assert m.rate(5.0) == 0.0
    with pytest.raises(ValueError, match='window'):
        RateMeter(0.0)


def test_array() -> None:
    st = loop_status('n', 'hw', 'tracking', {'odom': 0.0})
    arr = diagnostic_array(Time(sec=3, nanosec=5), [st])
    assert arr.header.stamp.sec == 3 and arr.status[0].level == OK
