"""
The disturbance observer of torque mode (docs/design.md section 5.4), against hand-computed cases.

With q the observer state, f_hat = q - L z and q_dot = L (a - f_hat) (a the commanded
acceleration), one control period dt on a robot whose true acceleration is a - f gives
f_hat_{k+1} = f_hat_k + L dt (f - f_hat_k): from f_hat_0 = 0,
f_hat_k = f (1 - (1 - L dt)^k), whatever the law commands and whether a limit cuts it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from smc_tracker.core.controllers import advance_memory, control, ControllerParams, initial_memory
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.limits import LimitParams
from smc_tracker.core.model import RobotParams, step
from smc_tracker.core.references import Circle
from smc_tracker.core.simulate import RunSpec, simulate


@pytest.mark.parametrize('limits', [LimitParams.off(), LimitParams()])
@pytest.mark.parametrize('controller', ['smc', 'kanayama'])
def test_estimate_follows_the_first_order_recursion(limits: LimitParams,
                                                    controller: str) -> None:
    gain, dt, f = 20.0, 0.01, (0.4, -0.3)     # [1/s], [s], [m/s^2, rad/s^2]
    prm = ControllerParams(controller=controller, observer_bandwidth=gain, dt=dt,
                           limits=limits)
    circle = Circle(radius=2.0, speed=1.0)
    ref0 = circle.sample(0.0)
    x = (ref0.x + 0.1, ref0.y - 0.05, ref0.theta + 0.2, 0.3, -0.2)
    mem = initial_memory(ref0, prm)
    cut = 0
    for k in range(300):
        c = control(x, circle.sample(k * dt), mem, prm)
        want = (1.0 - (1.0 - gain * dt) ** k)
        assert c.f1_hat == pytest.approx(f[0] * want, abs=1e-9), k
        assert c.f2_hat == pytest.approx(f[1] * want, abs=1e-9), k
        cut += c.saturation != 0
        x = step(x, (c.vdot - f[0], c.wdot - f[1]), dt)
        mem = advance_memory(mem, c, dt)
    if limits != LimitParams.off():
        assert cut > 0   # the recursion holds through the torque and acceleration cuts


def test_off_is_the_law_without_observer() -> None:
    circle = Circle(radius=2.0, speed=1.0)
    ref0 = circle.sample(0.0)
    x = (ref0.x + 0.1, ref0.y, ref0.theta, 0.5, 0.0)
    prm = ControllerParams()
    c = control(x, ref0, initial_memory(ref0, prm), prm)
    assert (c.f1_hat, c.f2_hat, c.q1_dot, c.q2_dot) == (0.0, 0.0, 0.0, 0.0)


def test_the_sliding_surface_sees_only_the_estimation_error() -> None:
    """
    With the observer, sdot = D - A (f - f_hat) (A the 2x2 matrix of the law, row 1 (-1, y_e)).

    Measured by a forward difference along a run at dt = 0.1 ms with a constant f,
    limits off: the residual of s1_dot against D1 - (A (f - f_hat))_1 is the O(dt) of the
    difference, while f itself (0.4 m/s^2) would be visible.
    """
    dt, gain, f = 1e-4, 200.0, (0.4, 0.0)
    prm = ControllerParams(observer_bandwidth=gain, dt=dt, limits=LimitParams.off())
    circle = Circle(radius=2.0, speed=1.0)
    ref0 = circle.sample(0.0)
    x = (ref0.x, ref0.y - 0.2, ref0.theta, 1.0, 0.5)
    mem = initial_memory(ref0, prm)
    rows = []
    for k in range(4000):
        c = control(x, circle.sample(k * dt), mem, prm)
        rows.append((c.s1, c.f1_hat, c.r1))
        x = step(x, (c.vdot - f[0], c.wdot - f[1]), dt)
        mem = advance_memory(mem, c, dt)
    s1, fh, r1 = np.asarray(rows).T
    sd = np.diff(s1) / dt
    d1 = -(prm.k1 * r1[:-1] + prm.l1) * np.sign(s1[:-1])
    pred = d1 + (f[0] - fh[:-1])            # row 1 of A is (-1, y_e); f2 = 0
    same = np.sign(s1[:-1]) == np.sign(s1[1:])
    assert same.sum() > 200
    assert np.median(np.abs(sd[same] - pred[same])) < 0.01
    # the law alone would predict D1 + f: off by f_hat, most of f once the estimate settled
    settled = same & (np.arange(len(sd)) > 100)
    assert settled.sum() > 100
    assert np.median(np.abs(sd[settled] - (d1[settled] + f[0]))) > 0.3


def _rms(res: object, i: int) -> float:
    st, ref, t = res.state[i], res.ref, res.t   # type: ignore[attr-defined]
    half = t >= 0.5 * t[-1]
    e = np.hypot(st[half, 0] - ref[half, 1], st[half, 1] - ref[half, 2])
    return float(np.sqrt(np.mean(e * e)))


def test_no_steady_error_on_a_heavier_robot_with_friction() -> None:
    """1 m/s circle, 10 ms, shipped limits; plant mass +15 %, inertia +20 %, joint friction."""
    circle = Circle(radius=2.0, speed=1.0, duration=20.0)
    r0 = circle.sample(0.0)
    plant = RobotParams(mass=11.5, inertia=0.36, friction_viscous=0.005,
                        friction_coulomb=0.02)
    off = DisturbanceParams(enabled=False)
    runs = [RunSpec(ControllerParams(controller=c, dt=0.01, observer_bandwidth=g),
                    (r0.x, r0.y, r0.theta), disturbance=off, plant=plant)
            for c in ('smc', 'kanayama') for g in (0.0, 20.0)]
    res = simulate(circle, runs, 20.0)
    smc_off, smc_on, kan_off, kan_on = (_rms(res, i) for i in range(4))
    assert smc_off > 1e-3 and kan_off > 5e-3           # the steady error of the mismatch
    assert smc_on < 1e-5 and kan_on < 1e-5
    assert math.isfinite(smc_on)


def test_rest_laws_hold_with_the_observer_on_a_heavier_robot() -> None:
    """Bay track, 10 ms, L = 20 1/s, mass +15 %, inertia +20 %, joint friction uncompensated."""
    from smc_tracker.analysis.park_hold import DISTRIBUTIONS, hold_check
    plant = RobotParams(mass=11.5, inertia=0.36, friction_viscous=0.005,
                        friction_coulomb=0.02)
    r = hold_check('bay', 0.01, DISTRIBUTIONS, range(5), ControllerParams(observer_bandwidth=20.0),
                   plant=plant)
    assert r.passed.all(), list(zip(r.seeds, r.pos_max, r.head_max, r.swing_max))
