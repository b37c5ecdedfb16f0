"""Robot model against hand computations: H, (7)/(8), errors (3)/(4), RK4 step."""

from __future__ import annotations

import math

import numpy as np
import pytest

from smc_tracker.core.model import (
    accel_from_torque, dynamics, error_rates, h_matrix, posture_error, RobotParams, step,
    torque_from_accel,
)
from smc_tracker.core.ops import NUMPY, SCALAR

# a second robot: m = 4 kg, I = 0.08 kg m^2, r = 0.1 m, b = 0.25 m
OTHER = RobotParams(mass=4.0, inertia=0.08, wheel_radius=0.1, half_axle=0.25)


def test_h_matrix_defaults_by_hand() -> None:
    # m r / 2 = 10 * 0.05 / 2 = 0.25 ; I r / (2 b) = 0.3 * 0.05 / 0.4 = 0.0375
    np.testing.assert_allclose(h_matrix(RobotParams()), [[0.25, 0.0375], [0.25, -0.0375]],
                               rtol=0, atol=1e-15)


def test_h_matrix_second_robot_by_hand() -> None:
    # m r / 2 = 4 * 0.1 / 2 = 0.2 ; I r / (2 b) = 0.08 * 0.1 / 0.5 = 0.016
    np.testing.assert_allclose(h_matrix(OTHER), [[0.2, 0.016], [0.2, -0.016]], rtol=0, atol=1e-15)


@pytest.mark.parametrize('name', ['mass', 'inertia', 'wheel_radius', 'half_axle'])
@pytest.mark.parametrize('bad', [0.0, -1.0, math.nan, math.inf])
def test_robot_params_reject_non_positive(name: str, bad: float) -> None:
    with pytest.raises(ValueError, match=name):
        RobotParams(**{name: bad})


def test_torque_accel_hand_numbers_defaults() -> None:
    # tau = H (1, 2): tau_R = 0.25 + 0.075 = 0.325, tau_L = 0.25 - 0.075 = 0.175 [N m]
    tr, tl = torque_from_accel(1.0, 2.0, RobotParams())
    assert tr == pytest.approx(0.325, abs=1e-15)
    assert tl == pytest.approx(0.175, abs=1e-15)
    # vdot = (tau_R + tau_L) / (m r) = 1.5 / 0.5 = 3 ; wdot = b (tau_R - tau_L) / (I r)
    #      = 0.2 * 0.5 / 0.015 = 6.666...
    vd, wd = accel_from_torque(1.0, 0.5, RobotParams())
    assert vd == pytest.approx(3.0, abs=1e-14)
    assert wd == pytest.approx(20.0 / 3.0, abs=1e-13)


def test_torque_accel_hand_numbers_second_robot() -> None:
    # vdot = (2 + 1) / (4 * 0.1) = 7.5 ; wdot = 0.25 * (2 - 1) / (0.08 * 0.1) = 31.25
    vd, wd = accel_from_torque(2.0, 1.0, OTHER)
    assert vd == pytest.approx(7.5, abs=1e-13)
    assert wd == pytest.approx(31.25, abs=1e-12)
    tr, tl = torque_from_accel(7.5, 31.25, OTHER)
    assert (tr, tl) == (pytest.approx(2.0, abs=1e-13), pytest.approx(1.0, abs=1e-13))


@pytest.mark.parametrize('p', [RobotParams(), OTHER])
def test_torque_accel_are_inverse_and_match_h(p: RobotParams, rng: np.random.Generator) -> None:
    acc = rng.normal(0.0, 10.0, (2, 50))
    tr, tl = torque_from_accel(acc[0], acc[1], p)
    np.testing.assert_allclose(np.stack([tr, tl]), h_matrix(p) @ acc, rtol=1e-13, atol=1e-13)
    vd, wd = accel_from_torque(tr, tl, p)
    np.testing.assert_allclose(np.stack([vd, wd]), acc, rtol=1e-12, atol=1e-12)
    tau = rng.normal(0.0, 3.0, (2, 50))
    back = torque_from_accel(*accel_from_torque(tau[0], tau[1], p), p)
    np.testing.assert_allclose(np.stack(back), tau, rtol=1e-12, atol=1e-12)
    # and H^-1 of the hand formulas
    np.testing.assert_allclose(np.linalg.solve(h_matrix(p), tau),
                               np.stack(accel_from_torque(tau[0], tau[1], p)), rtol=1e-12)


@pytest.mark.parametrize('ops', [SCALAR, NUMPY])
@pytest.mark.parametrize('robot, ref, expect', [
    # robot at (1, 2) facing +y (pi/2)
    ((1.0, 2.0, math.pi / 2), (1.0, 5.0, math.pi / 2), (3.0, 0.0, 0.0)),     # straight ahead
    ((1.0, 2.0, math.pi / 2), (0.0, 2.0, math.pi / 2), (0.0, 1.0, 0.0)),     # beside, left
    ((1.0, 2.0, math.pi / 2), (3.0, 2.0, math.pi / 2), (0.0, -2.0, 0.0)),    # beside, right
    ((1.0, 2.0, math.pi / 2), (1.0, 0.0, 0.0), (-2.0, 0.0, -math.pi / 2)),   # behind
    # robot at the origin facing +x: errors are world offsets
    ((0.0, 0.0, 0.0), (3.0, 4.0, 1.0), (3.0, 4.0, 1.0)),
    # 30 deg heading, reference 2 m along the heading and 1 m to its left
    ((0.0, 0.0, math.pi / 6),
     (2.0 * math.cos(math.pi / 6) - math.sin(math.pi / 6),
      2.0 * math.sin(math.pi / 6) + math.cos(math.pi / 6), math.pi / 6), (2.0, 1.0, 0.0)),
    # theta wrap: 3 - (-3) = 6 rad -> 6 - 2 pi
    ((0.0, 0.0, -3.0), (0.0, 0.0, 3.0), (0.0, 0.0, 6.0 - 2.0 * math.pi)),
    ((0.0, 0.0, 3.0), (0.0, 0.0, -3.0), (0.0, 0.0, 2.0 * math.pi - 6.0)),
    # exactly pi apart wraps to -pi (range [-pi, pi))
    ((0.0, 0.0, 0.0), (0.0, 0.0, math.pi), (0.0, 0.0, -math.pi)),
])
def test_posture_error_hand_cases(ops, robot, ref, expect) -> None:  # noqa: ANN001
    got = posture_error(ops, *(ops.asnum(c) for c in robot), *(ops.asnum(c) for c in ref))
    np.testing.assert_allclose(np.array(got, dtype=float), expect, rtol=0, atol=1e-12)


def _arc_pose(x0: float, y0: float, th0: float, v: float, w: float, t: float) -> tuple[float, ...]:
    """Exact pose after driving constant (v [m/s], w [rad/s]) for t [s] (w != 0)."""
    th = th0 + w * t
    return (x0 + v / w * (math.sin(th) - math.sin(th0)),
            y0 - v / w * (math.cos(th) - math.cos(th0)), th)


def test_error_dynamics_match_finite_differences() -> None:
    # robot and reference each on an exact arc (constant v, w): (3) in closed form
    vc, wc = 1.3, -0.6
    vr, wr = 0.9, 0.45
    h = 1e-5
    for t in np.linspace(0.1, 6.0, 25):
        def err(tt: float) -> np.ndarray:
            xc, yc, thc = _arc_pose(0.3, -1.0, 0.2, vc, wc, tt)
            xr, yr, thr = _arc_pose(2.0, 1.0, 2.5, vr, wr, tt)
            return np.array(posture_error(SCALAR, xc, yc, thc, xr, yr, thr))
        e = err(t)
        fd = (err(t + h) - err(t - h)) / (2.0 * h)
        fd[2] = (math.remainder(err(t + h)[2] - err(t - h)[2], 2 * math.pi)) / (2.0 * h)
        rates = error_rates(SCALAR, e[0], e[1], e[2], vc, wc, vr, wr)
        np.testing.assert_allclose(rates, fd, rtol=0, atol=1e-7)


def test_rk4_step_against_exact_arc() -> None:
    x0 = (0.5, -0.2, 0.3, 2.0, 3.0)  # [m, m, rad, m/s, rad/s]
    exact = _arc_pose(0.5, -0.2, 0.3, 2.0, 3.0, 1.0)
    x = x0
    for _ in range(1000):
        x = step(x, (0.0, 0.0), 1e-3)
    assert abs(x[2] - exact[2]) < 1e-12
    assert math.hypot(x[0] - exact[0], x[1] - exact[1]) < 1e-9
    assert x[3] == 2.0 and x[4] == 3.0
    # local error is O(dt^5): halving dt divides it by about 32
    errs = []
    for dt in (0.1, 0.05, 0.025):
        one = step(x0, (0.0, 0.0), dt)
        ex = _arc_pose(0.5, -0.2, 0.3, 2.0, 3.0, dt)
        errs.append(math.hypot(one[0] - ex[0], one[1] - ex[1]))
    for big, small in zip(errs, errs[1:]):
        assert 24.0 < big / small < 40.0, errs


def test_rk4_step_with_acceleration_step_halving() -> None:
    # v, w linear in time: the velocity part must be exact, the pose error O(dt^5)
    x0 = (0.0, 0.0, 0.1, 6.0, 10.0)
    acc = (20.0, 60.0)  # [m/s^2, rad/s^2] the default limits
    dt = 1e-3
    one = step(x0, acc, dt)
    half = step(step(x0, acc, dt / 2), acc, dt / 2)
    assert one[3] == pytest.approx(6.0 + 20.0 * dt, abs=1e-15)
    assert one[4] == pytest.approx(10.0 + 60.0 * dt, abs=1e-15)
    # theta = th0 + w0 t + al t^2 / 2 is a quadratic: RK4 is exact for it
    assert one[2] == pytest.approx(0.1 + 10.0 * dt + 30.0 * dt * dt, abs=1e-15)
    # step-halving estimate of the local error: e(dt) - 2 e(dt/2) = (15/16) e(dt)
    est = math.hypot(one[0] - half[0], one[1] - half[1]) * 16.0 / 15.0
    assert est < 1e-12  # measured 1.9e-13 m with both accelerations at their limits
    # model.py's bound (< 1e-13 m at 1 ms, |v| <= 6 m/s, |w| <= 10 rad/s), zero acceleration
    c1 = step(x0, (0.0, 0.0), dt)
    c2 = step(step(x0, (0.0, 0.0), dt / 2), (0.0, 0.0), dt / 2)
    assert math.hypot(c1[0] - c2[0], c1[1] - c2[1]) * 16.0 / 15.0 < 1e-13
    # and the estimate is a real O(dt^5) error at a coarse step
    ests = []
    for h in (0.08, 0.04):
        a1 = step(x0, acc, h)
        a2 = step(step(x0, acc, h / 2), acc, h / 2)
        ests.append(math.hypot(a1[0] - a2[0], a1[1] - a2[1]))
    assert 20.0 < ests[0] / ests[1] < 45.0, ests


def test_step_floats_and_arrays_agree(rng: np.random.Generator) -> None:
    xs = rng.normal(0.0, 1.0, (5, 20))
    acc = rng.normal(0.0, 5.0, (2, 20))
    batch = step(tuple(xs), (acc[0], acc[1]), 1e-3)
    for i in range(20):
        one = step(tuple(float(c) for c in xs[:, i]), (float(acc[0, i]), float(acc[1, i])), 1e-3)
        np.testing.assert_allclose([c[i] for c in batch], one, rtol=1e-14, atol=1e-15)


def test_dynamics_values_and_shapes() -> None:
    p = RobotParams()
    x = np.array([1.0, 2.0, math.pi / 2, 2.0, 1.0])
    u = np.array([0.325, 0.175])  # = H (1, 2)
    xd = dynamics(0.0, x, u, p)
    assert xd.shape == (5,)
    np.testing.assert_allclose(xd, [0.0, 2.0, 1.0, 1.0, 2.0], atol=1e-12)
    xd = dynamics(0.0, x, u, p, np.array([0.5, -0.5]))
    np.testing.assert_allclose(xd, [0.0, 2.0, 1.0, 0.5, 2.5], atol=1e-12)
    xb = np.tile(x[:, None], (1, 7))
    ub = np.tile(u[:, None], (1, 7))
    xdb = dynamics(0.0, xb, ub, p, np.zeros((2, 7)))
    assert xdb.shape == (5, 7)
    np.testing.assert_allclose(xdb, np.tile([[0.0], [2.0], [1.0], [1.0], [2.0]], (1, 7)),
                               atol=1e-12)
