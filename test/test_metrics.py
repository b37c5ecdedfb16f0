"""Metrics on hand-built arrays (values computed by hand in the comments)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from smc_tracker.core.metrics import (
    chattering_index, compute_metrics, control_effort, METRIC_KEYS, reaching_time, rms,
    settling_time,
)

T5 = np.array([0.0, 0.1, 0.2, 0.3, 0.4])


def test_reaching_time_first_time_after_which_both_stay_below() -> None:
    s1 = np.array([1.0, 0.01, 0.2, 0.02, 0.01])   # dips below, leaves, comes back at 0.3 s
    s2 = np.array([0.2, 0.01, 0.01, 0.0, -0.04])
    assert reaching_time(T5, s1, s2) == pytest.approx(0.3)
    # s2 negative but small counts as below: |s| is compared
    assert reaching_time(T5, s1, -s2) == pytest.approx(0.3)
    # measured from the first sample, not from t = 0
    assert reaching_time(T5 + 2.0, s1, s2) == pytest.approx(0.3)
    # below from the start
    assert reaching_time(T5, np.zeros(5), np.zeros(5)) == 0.0
    # never (fails at the last sample) -> None
    assert reaching_time(T5, s1, np.array([0.0, 0.0, 0.0, 0.0, 0.06])) is None
    # a custom threshold
    assert reaching_time(T5, s1, s2, threshold=0.3) == pytest.approx(0.1)


def test_settling_time_position_and_heading() -> None:
    pe = np.array([1.0, 0.04, 0.04, 0.01, 0.0])
    he = np.array([0.0, 0.2, -0.04, 0.04, -0.049])
    assert settling_time(T5, pe, he) == pytest.approx(0.2)   # heading is bad at 0.1 s
    assert settling_time(T5, pe, np.zeros(5)) == pytest.approx(0.1)
    assert settling_time(T5, pe, np.array([0, 0, 0, 0, -0.06])) is None
    assert settling_time(T5, np.array([0, 0, 0, 0, 0.05]), np.zeros(5)) is None  # < is strict


def test_rms_non_uniform_time_stamps() -> None:
    t = np.array([0.0, 1.0, 3.0])
    x = np.array([1.0, 2.0, 3.0])
    # hold weights: 1, 2 and, for the last sample, the median step 1.5
    # rms = sqrt((1 * 1 + 2 * 4 + 1.5 * 9) / 4.5) = sqrt(5)
    assert rms(t, x) == pytest.approx(math.sqrt(5.0), rel=1e-14)
    # a uniform run and the same signal sampled twice as often (held) agree
    tu = np.arange(0.0, 10.0, 1.0)
    xu = np.sin(tu)
    tf = np.arange(0.0, 10.0, 0.5)
    xf = np.repeat(xu, 2)
    assert rms(tf, xf) == pytest.approx(rms(tu, xu), rel=1e-12)
    assert rms(t, -x) == rms(t, x)


def test_chattering_index_of_square_wave() -> None:
    dt, amp, n = 1e-3, 2.0, 1001
    t = np.arange(n) * dt
    sq = amp * np.where(np.arange(n) % 2 == 0, 1.0, -1.0)   # switches every step
    # total variation (n - 1) 2 A over (n - 1) dt -> 2 A / dt = 4000
    assert chattering_index(t, sq, np.zeros(n)) == pytest.approx(2 * amp / dt, rel=1e-9)
    # both channels add
    assert chattering_index(t, sq, sq) == pytest.approx(4 * amp / dt, rel=1e-9)
    # a ramp of slope 3 scores its slope; a constant scores 0
    assert chattering_index(t, 3.0 * t, np.zeros(n)) == pytest.approx(3.0, rel=1e-9)
    assert chattering_index(t, np.full(n, 5.0), np.full(n, -1.0)) == 0.0
    # a square wave of period 0.2 s (switch every 0.1 s) over 1 s: 10 switches of 2 A
    t2 = np.arange(1001) * 1e-3
    slow = amp * np.where(np.floor(t2 / 0.1 + 1e-9) % 2 == 0, 1.0, -1.0)
    assert chattering_index(t2, slow, np.zeros(1001)) == pytest.approx(10 * 2 * amp, rel=1e-9)


def test_control_effort_by_hand() -> None:
    t = np.array([0.0, 1.0, 3.0])
    # weights 1, 2, 1.5: 1 * (1 + 0) + 2 * (4 + 1) + 1.5 * (0 + 4) = 17
    assert control_effort(t, np.array([1.0, 2.0, 0.0]), np.array([0.0, 1.0, 2.0])) == \
        pytest.approx(17.0)


def test_compute_metrics_keys_and_values() -> None:
    t = np.array([0.0, 1.0, 2.0, 3.0])
    xe = np.array([3.0, 0.3, 0.0, 0.0])
    ye = np.array([4.0, 0.4, 0.03, 0.0])
    the = np.array([0.5, 0.1, -0.01, -0.02])
    s = np.array([1.0, 0.1, 0.0, 0.0])
    u = np.array([1.0, -1.0, 1.0, -1.0])
    m = compute_metrics(t, xe, ye, the, s, s, u, 0 * u)
    assert set(m) == set(METRIC_KEYS)
    assert m['finite'] is True and m['diverged_at_s'] is None
    assert m['settling_time_s'] == pytest.approx(2.0)
    assert m['reaching_time_s'] == pytest.approx(2.0)
    assert m['final_position_error_m'] == 0.0
    assert m['final_heading_error_rad'] == pytest.approx(0.02)
    # position errors 5, 0.5, 0.03, 0 with weights 1: rms = sqrt((25 + .25 + .0009) / 4)
    assert m['rms_position_error_m'] == pytest.approx(math.sqrt(25.2509 / 4))
    # second half: t >= 1.5 -> samples 0.03, 0
    assert m['steady_rms_position_error_m'] == pytest.approx(math.sqrt(0.0009 / 2))
    assert m['chattering_index'] == pytest.approx(6.0 / 3.0)


def test_compute_metrics_divergence() -> None:
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    xe = np.array([1.0, 0.5, 0.2, math.nan, math.nan])
    z = np.zeros(5)
    m = compute_metrics(t, xe, z, z, z, z, z, z)
    assert m['finite'] is False
    assert m['diverged_at_s'] == 3.0
    assert m['final_position_error_m'] == pytest.approx(0.2)   # last finite sample
    assert m['settling_time_s'] is None and m['reaching_time_s'] is None
    # an explicit divergence time wins; inf counts as non-finite too
    u = np.array([0.0, 1.0, math.inf, 0.0, 0.0])
    m = compute_metrics(t, z, z, z, z, z, u, z, diverged_at=1.5)
    assert m['finite'] is False and m['diverged_at_s'] == 1.5
    assert m['final_position_error_m'] == 0.0
    # finite arrays but a divergence time given -> not finite
    m = compute_metrics(t, z, z, z, z, z, z, z, diverged_at=4.0)
    assert m['finite'] is False and m['diverged_at_s'] == 4.0
    # nan divergence time means none
    m = compute_metrics(t, z, z, z, z, z, z, z, diverged_at=math.nan)
    assert m['finite'] is True and m['diverged_at_s'] is None
    # non-finite from the first sample: nothing measurable, still keyed
    m = compute_metrics(t, np.full(5, math.nan), z, z, z, z, z, z)
    assert set(m) == set(METRIC_KEYS)
    assert m['finite'] is False and m['diverged_at_s'] == 0.0
    assert m['rms_position_error_m'] is None
