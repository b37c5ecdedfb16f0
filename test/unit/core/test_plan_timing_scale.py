"""
The plan timing's cost is linear in the poses, and its solvers are those of the mathematics.

The natural spline's tridiagonal system and the Whittaker filter's
pentadiagonal one are checked against the same systems written out densely
here (small n); the cost is checked by counting bytes (tracemalloc peak) at
n and 10 n poses, and a plan of 100,000 poses (the default
``max_trajectory_points``) is timed within a bounded memory. A hairpin
whose headings follow the travel stops at its cusp (the motion reverses).
"""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest
from smc_tracker.core import path_timing as pt
from smc_tracker.core.path_timing import PlanLimits, time_plan
from smc_tracker.errors import TrajectoryError


def _meander(n: int, step: float = 0.02) -> list[tuple[float, float, float]]:
    s = step * np.arange(n)
    return list(zip(s.tolist(), (2.0 * np.sin(s / 5.0)).tolist(), [math.nan] * n))


def _peak_bytes(poses: list[tuple[float, float, float]], lim: PlanLimits) -> int:
    tracemalloc.start()
    try:
        time_plan(poses, lim)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize('n', [3, 4, 7, 40, 41])
def test_natural_spline_solves_the_dense_system(n: int) -> None:
    rng = np.random.default_rng(n)
    u = np.cumsum(rng.uniform(0.05, 1.0, n))
    y = rng.normal(size=(n, 2))
    h = np.diff(u)
    # the natural spline's conditions, row by row: m_0 = m_{n-1} = 0 and the interior
    a = np.zeros((n, n))
    rhs = np.zeros((n, 2))
    a[0, 0] = a[-1, -1] = 1.0
    for i in range(1, n - 1):
        a[i, i - 1], a[i, i], a[i, i + 1] = h[i - 1], 2.0 * (h[i - 1] + h[i]), h[i]
        rhs[i] = 6.0 * ((y[i + 1] - y[i]) / h[i] - (y[i] - y[i - 1]) / h[i - 1])
    want = np.linalg.solve(a, rhs)
    got = pt._natural_spline(u, y)
    assert np.max(np.abs(got - want)) < 1e-10 * max(1.0, np.max(np.abs(want)))
    # and the spline it makes: C2 at the knots (second derivatives agree from both sides)
    for col in range(2):
        m = got[:, col]
        left = pt._spline_eval(u, y[:, col], m, u[1:-1] - 1e-9)[2]
        right = pt._spline_eval(u, y[:, col], m, u[1:-1] + 1e-9)[2]
        assert np.max(np.abs(left - right)) < 1e-6 * max(1.0, float(np.max(np.abs(m)))) / h.min()


@pytest.mark.parametrize('n,lam', [(4, 0.5), (5, 10.0), (8, 100.0), (31, 3.0), (32, 1e3)])
def test_whittaker_solves_the_dense_system(n: int, lam: float) -> None:
    rng = np.random.default_rng(n)
    p = rng.normal(size=(n, 2))
    d = np.zeros((n - 2, n))
    for k in range(n - 2):
        d[k, k:k + 3] = (1.0, -2.0, 1.0)
    want = np.linalg.solve(np.eye(n) + lam * d.T @ d, p)
    want[0], want[-1] = p[0], p[-1]
    got = pt._whittaker(p, lam)
    assert np.max(np.abs(got - want)) < 1e-9


def test_speed_profile_equals_the_forward_backward_recursion() -> None:
    rng = np.random.default_rng(3)
    s = np.concatenate([[0.0], np.cumsum(rng.uniform(0.005, 0.05, 400))])
    v_lim = rng.uniform(0.05, 2.0, len(s))
    a_max, v0 = 0.7, 0.4
    # the recursion of the module docstring, step 5
    v = np.empty(len(s))
    v[0] = min(v0, v_lim[0])
    for i in range(len(s) - 1):
        v[i + 1] = min(v_lim[i + 1], math.sqrt(v[i] ** 2 + 2.0 * a_max * (s[i + 1] - s[i])))
    v[-1] = 0.0
    for i in range(len(s) - 2, -1, -1):
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2.0 * a_max * (s[i + 1] - s[i])))
    got = pt._speed_profile(s, v_lim.copy(), v0, a_max)
    assert np.max(np.abs(got - v)) < 1e-9


def test_plan_memory_is_linear_in_the_poses() -> None:
    lim = PlanLimits(smoothing=0.1)   # the Whittaker filter too
    small = _peak_bytes(_meander(500), lim)
    large = _peak_bytes(_meander(5000), lim)
    # linear: 10 times the poses, about 10 times the memory (a dense n x n solve: 100 times)
    assert large < 15 * small, (small, large)


def test_plan_of_100000_poses_is_timed_in_bounded_memory() -> None:
    poses = _meander(100_000)
    tracemalloc.start()
    try:
        st = time_plan(poses, PlanLimits(), None, 0)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert len(st.points) > 100_000
    assert peak < 100e6, peak
    # the same plan within the default max_trajectory_points: refused before the timing
    # (its polyline alone, at plan.spacing, gives more points), with a named reason
    with pytest.raises(TrajectoryError, match='more than max_trajectory_points = 100000'):
        time_plan(poses, PlanLimits(), None, 100_000)


def _hairpin(turned: bool) -> list[tuple[float, float, float]]:
    out = [(0.1 * i, 0.0, 0.0) for i in range(21)]
    back = math.pi if turned else 0.0
    out += [(2.0 - 0.1 * i, 0.02 * i if i < 3 else 0.05, back) for i in range(1, 21)]
    return out


@pytest.mark.parametrize('turned', [True, False])
def test_a_hairpin_stops_at_its_cusp(turned: bool) -> None:
    lim = PlanLimits(v_max=1.0, a_max=1.0, lateral_a_max=1.0, w_max=2.0)
    st = time_plan(_hairpin(turned), lim)
    dt = 0.002
    ts = np.arange(0.0, st.duration + dt, dt)
    refs = [st.sample(float(t)) for t in ts]
    v = np.array([r.v for r in refs])
    w = np.array([r.w for r in refs])
    # within the limits (1 %: the interpolation between the points)
    assert np.max(np.abs(v)) <= lim.v_max * 1.01
    assert np.max(np.abs(w)) <= lim.w_max * 1.01
    # the speed changes within a_max (the interpolation overshoots it by some 20 % where
    # the speed reaches v_max): no reversal at speed
    assert np.max(np.abs(np.diff(v))) / dt <= lim.a_max * 1.5
    # at rest at the cusp (the far end, x = 2 m)
    at_cusp = [r for r in refs if r.x > 2.0 - 1e-6]
    assert at_cusp and min(abs(r.v) for r in at_cusp) < 1e-6
    # with the headings turned the robot drives forward both ways and turns on the spot
    if turned:
        assert np.min(v) >= -1e-9
        assert 'turn' in st.kinds
    else:
        assert np.min(v) < -0.5
    assert (refs[-1].x, refs[-1].y) == pytest.approx((0.0, 0.05), abs=1e-9)


@pytest.mark.parametrize('n', [2, 3, 4, 9, 60])
def test_waypoint_spline_solves_the_dense_clamped_system(n: int) -> None:
    from smc_tracker.core.references import _clamped_spline_second_derivs
    rng = np.random.default_rng(n)
    t = np.cumsum(rng.uniform(0.1, 1.0, n))
    y = rng.normal(size=n)
    h = np.diff(t)
    # clamped ends y'(t_0) = y'(t_n) = 0 and the interior continuity rows, written out
    a = np.zeros((n, n))
    rhs = np.zeros(n)
    a[0, 0], a[0, 1] = 2.0 * h[0], h[0]
    rhs[0] = 6.0 * (y[1] - y[0]) / h[0]
    a[-1, -2], a[-1, -1] = h[-1], 2.0 * h[-1]
    rhs[-1] = -6.0 * (y[-1] - y[-2]) / h[-1]
    for i in range(1, n - 1):
        a[i, i - 1], a[i, i], a[i, i + 1] = h[i - 1], 2.0 * (h[i - 1] + h[i]), h[i]
        rhs[i] = 6.0 * ((y[i + 1] - y[i]) / h[i] - (y[i] - y[i - 1]) / h[i - 1])
    want = np.linalg.solve(a, rhs)
    assert np.max(np.abs(_clamped_spline_second_derivs(t, y) - want)) < 1e-9 * max(
        1.0, float(np.max(np.abs(want))))
