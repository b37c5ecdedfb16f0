"""References that rest, halt and reverse: closed forms checked by finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rest_checks import halt_track
from smc_tracker.core.references import arrive, parking, SmoothArcs, Waypoints
from test_references import _away_from as _away, _check_derivatives


@pytest.mark.parametrize('make', [arrive, parking])
def test_smooth_arcs_derivatives_and_continuity(make: object) -> None:
    traj: SmoothArcs = make()  # type: ignore[operator]
    ends = list(np.cumsum([s[0] for s in traj.segments]))
    _check_derivatives(traj, _away(np.linspace(0.01, traj.duration - 0.01, 300), ends))
    for te in ends:  # speed and acceleration continuous across segment ends
        a, b = traj.sample(te - 1e-9), traj.sample(te + 1e-9)
        assert math.hypot(a.x - b.x, a.y - b.y) < 1e-8
        assert abs(a.v - b.v) < 1e-7 and abs(a.a - b.a) < 1e-6
    last = traj.sample(traj.duration + 5.0)
    assert (last.v, last.w, last.a, last.alpha) == (0.0, 0.0, 0.0, 0.0)


def test_parking_geometry_by_hand() -> None:
    """3 m forward, then 2 m backwards on curvature -pi/4: the heading turns +pi/2."""
    p = parking()
    halt = p.sample(6.0)
    assert (halt.x, halt.y, halt.theta) == (pytest.approx(3.0), pytest.approx(0.0), 0.0)
    assert (halt.v, halt.w, halt.a, halt.alpha) == (0.0, 0.0, 0.0, 0.0)
    assert p.sample(8.0).v < 0.0   # reversing
    end = p.sample(p.duration)
    # arc from (3, 0, 0) with s = -2 m, kappa = -pi/4: theta = +pi/2,
    # x = 3 + (sin(pi/2) - 0) / kappa, y = 0 - (cos(pi/2) - 1) / kappa
    k = -math.pi / 4
    assert end.theta == pytest.approx(math.pi / 2)
    assert end.x == pytest.approx(3.0 + 1.0 / k)
    assert end.y == pytest.approx(1.0 / k)


def test_smooth_arcs_reject_bad_segments() -> None:
    with pytest.raises(ValueError, match=r'segments\[1\].*continuous'):
        SmoothArcs((0.0, 0.0, 0.0), ((1.0, 0.0, 1.0, 0.0), (1.0, 0.5, 0.0, 0.0)))
    with pytest.raises(ValueError, match=r'segments\[0\] duration'):
        SmoothArcs((0.0, 0.0, 0.0), ((0.0, 0.0, 1.0, 0.0),))
    with pytest.raises(ValueError, match=r'segments\[0\] must be 4 finite'):
        SmoothArcs((0.0, 0.0, 0.0), ((1.0, math.nan, 1.0, 0.0),))


def test_waypoint_halt_is_exactly_still_with_constant_heading() -> None:
    w = halt_track()
    assert [m[:2] for m in w.motions] == [(0.0, 6.0), (10.0, 16.0)]
    samples = [w.sample(float(t)) for t in np.linspace(6.0, 10.0, 4001)]
    assert all(r.v == 0.0 and r.w == 0.0 and r.a == 0.0 and r.alpha == 0.0 for r in samples)
    assert len({(r.x, r.y, r.theta) for r in samples}) == 1
    # the halt heading is the arrival tangent (not 0.0) and the departure leaves along it
    arrival = w.sample(6.0 - 1e-4).theta
    assert samples[0].theta == pytest.approx(arrival, abs=1e-3)
    assert abs(samples[0].theta) > 0.05
    assert w.sample(10.0 + 1e-4).theta == pytest.approx(samples[0].theta, abs=1e-3)
    # no ringing: the speed does not change sign inside a motion, and it is continuous
    for t0, t1, _ in w.motions:
        ts = np.linspace(t0 + 1e-3, t1 - 1e-3, 2000)
        v = np.array([w.sample(float(t)).v for t in ts])
        assert (v > 0.0).all()
    knots = [2.0, 4.0, 6.0, 10.0, 12.0, 14.0]
    _check_derivatives(w, _away(np.linspace(0.01, 15.99, 400), knots), tol=1e-5)


def test_waypoints_heading_at_rest_without_theta_is_the_last_tangent() -> None:
    w = Waypoints((0.0, 1.0, 2.0), (0.0, 1.0, 1.0), (0.0, 1.0, 2.0))
    end = w.sample(5.0)
    assert end.theta == pytest.approx(w.sample(2.0 - 1e-5).theta, abs=1e-3)
    assert end.theta > 1.0   # it arrives going up (+y), not at the 0.0 of a missing column
    start = w.sample(-1.0)
    assert start.theta == pytest.approx(w.sample(1e-5).theta, abs=1e-3)


def test_waypoints_theta_against_the_motion_means_reversing() -> None:
    # forward along +x, halt, back along -x while still facing +x
    w = Waypoints((0.0, 2.0, 4.0, 6.0, 8.0, 10.0), (0.0, 1.0, 2.0, 2.0, 1.0, 0.0),
                  (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert [m[2] for m in w.motions] == [False, True]
    fwd, back = w.sample(3.0), w.sample(7.0)
    assert fwd.v > 0.0 and fwd.theta == pytest.approx(0.0, abs=1e-9)
    assert back.v < 0.0 and back.theta == pytest.approx(0.0, abs=1e-9)
    _check_derivatives(w, _away(np.linspace(0.01, 9.99, 200), [2.0, 4.0, 6.0, 8.0]))
    # a theta column along the motion stays forward
    w2 = Waypoints((0.0, 2.0, 4.0), (0.0, 1.0, 2.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert [m[2] for m in w2.motions] == [False]
