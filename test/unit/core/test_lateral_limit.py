"""
The lateral acceleration limit of ``apply_limits``: |v' w'| <= limits.a_lat_max.

Hand-computed cases (v' = v + vdot dt, w' = w + wdot dt the velocities reached
in one period); the limit cuts the turn rate, keeps the speed, and is off in
the paper's experiment limits.
"""

from __future__ import annotations

import dataclasses

import pytest
from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.limits import apply_limits, LimitParams, SAT_LAT, SAT_WDOT, traction_excess
from smc_tracker.core.model import RobotParams
from smc_tracker.core.ops import SCALAR

DT = 0.01


def _prm(**lim: float) -> ControllerParams:
    off = dataclasses.asdict(LimitParams.off())
    return ControllerParams(dt=DT, limits=LimitParams(**{**off, **lim}))


def test_the_turn_rate_is_cut_to_the_lateral_limit_the_speed_kept() -> None:
    # v = 2, w = 2, vdot = 1, wdot = 10: v' = 2.01, w' = 2.1, v' w' = 4.221 > 4
    vdot, wdot, _, _, sat = apply_limits(SCALAR, 1.0, 10.0, 2.0, 2.0, _prm(a_lat_max=4.0))
    assert vdot == 1.0
    w_lat = 4.0 / 2.01
    assert w_lat == pytest.approx(1.990050, abs=1e-6)
    assert wdot == pytest.approx((w_lat - 2.0) / DT, rel=1e-12)   # -0.995 rad/s^2
    assert (2.0 + vdot * DT) * (2.0 + wdot * DT) == pytest.approx(4.0, rel=1e-12)
    assert sat == SAT_LAT


def test_within_the_limit_nothing_changes() -> None:
    # v' w' = 1.01 * 2.1 = 2.121 < 4
    out = apply_limits(SCALAR, 1.0, 10.0, 1.0, 2.0, _prm(a_lat_max=4.0))
    assert out[:2] == (1.0, 10.0) and out[4] == 0


def test_beyond_the_limit_the_turn_rate_comes_back_at_most_at_wdot_max() -> None:
    # v = 2.3, w = 7.9 (v w = 18.2): w' <= 7 / 2.3 = 3.04 asks -486 rad/s^2, cut to -40
    vdot, wdot, _, _, sat = apply_limits(SCALAR, 0.0, 5.0, 2.3, 7.9,
                                         _prm(a_lat_max=7.0, wdot_max=40.0))
    assert (vdot, wdot) == (0.0, -40.0)
    assert sat == SAT_LAT   # the law's 5 rad/s^2 within wdot_max: the lateral cut's bit
    # the law asking beyond wdot_max: that bit too
    _, wdot, _, _, sat = apply_limits(SCALAR, 0.0, 50.0, 2.3, 7.9,
                                      _prm(a_lat_max=7.0, wdot_max=40.0))
    assert wdot == -40.0 and sat == SAT_LAT | SAT_WDOT
    # reversing: |v'| counts, the sign of w kept
    _, wdot, _, _, _ = apply_limits(SCALAR, 0.0, -5.0, -2.0, -3.0, _prm(a_lat_max=4.0))
    assert wdot == pytest.approx((-2.0 + 3.0) / DT, rel=1e-12)     # w' = -4 / 2 = -2


def test_the_limit_is_off_in_the_experiment_and_off_limits_and_checked_for_traction() -> None:
    assert LimitParams.experiment().a_lat_max == 0.0
    assert LimitParams.off().a_lat_max == 0.0
    robot = RobotParams()
    assert LimitParams().a_lat_max <= robot.mu * 9.81   # the shipped default within mu g
    assert not [e for e in traction_excess(LimitParams(), robot) if 'a_lat_max' in e]
    excess = traction_excess(dataclasses.replace(LimitParams(), a_lat_max=9.0), robot)
    assert any(e.startswith('limits.a_lat_max = 9 m/s^2 >') for e in excess), excess
    with pytest.raises(ValueError, match='limits.a_lat_max'):
        LimitParams(a_lat_max=-1.0)
