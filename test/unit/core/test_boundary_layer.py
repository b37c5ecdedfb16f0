"""
The boundary layer of the tracking law's switching term (docs/design.md section 5.5).

``boundary_layer`` n > 0 makes D = -(k R(max(|s|, B)) + l) sat(s / B), B = n dt (k + l):
the law as published outside the layer, linear with gain (k R(B) + l) / B <= 1 / (n dt)
inside it. Checked against hand values, on the sampled recursion s_{k+1} = s_k + dt D(s_k),
and in closed loop at 10 ms, where sgn(s) chatters and the layer does not.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from smc_tracker.core.controllers import (advance_memory, control, ControllerParams,
                                          initial_memory, LAWS, reaching_law)
from smc_tracker.core.model import step
from smc_tracker.core.ops import NUMPY, SCALAR
from smc_tracker.core.references import Circle
from smc_tracker.core.simulate import RunSpec, simulate


def _r_proposed(a: float, prm: ControllerParams) -> float:
    return a ** prm.alpha / (prm.p + (1.0 - prm.p) * math.exp(-prm.beta * a ** prm.gamma))


def test_hand_values_inside_and_outside_the_layer() -> None:
    prm = ControllerParams(law='proposed', boundary_layer=1.0, dt=0.01)
    k, lr = 5.0, 0.6
    b = 1.0 * 0.01 * (k + lr)                       # 0.056
    gain = (k * _r_proposed(b, prm) + lr) / b
    for s in (0.01, -0.03, 0.0, b):
        d, r = reaching_law(SCALAR, s, k, lr, prm)
        assert r == pytest.approx(_r_proposed(b, prm), rel=1e-12)
        assert d == pytest.approx(-gain * s, rel=1e-12, abs=1e-15)
    for s in (0.2, -1.5):                            # outside: the law as published
        d, r = reaching_law(SCALAR, s, k, lr, prm)
        assert r == pytest.approx(_r_proposed(abs(s), prm), rel=1e-12)
        assert d == pytest.approx(-(k * r + lr) * math.copysign(1.0, s), rel=1e-12)
    assert gain * prm.dt <= 1.0                      # R(B) <= 1: at most 1 / (n dt)


@pytest.mark.parametrize('law', LAWS)
def test_off_is_sgn_and_smc_paper_ignores_it(law: str) -> None:
    s = np.linspace(-2.0, 2.0, 41)
    off = reaching_law(NUMPY, s, 5.0, 0.6, ControllerParams(law=law))
    paper = reaching_law(NUMPY, s, 5.0, 0.6,
                         ControllerParams(controller='smc-paper', law=law, boundary_layer=2.0))
    on = reaching_law(NUMPY, s, 5.0, 0.6, ControllerParams(law=law, boundary_layer=2.0))
    np.testing.assert_array_equal(off[0], paper[0])
    # the layer changes D only within B = 2 dt (k + l) of s = 0, continuously at its edge
    b = 2.0 * ControllerParams().dt * 5.6
    out = np.abs(s) >= b
    np.testing.assert_array_equal(on[0][out], off[0][out])
    assert np.all(np.abs(on[0][~out]) < np.abs(off[0][~out]) + 1e-15)
    edge = reaching_law(SCALAR, b * (1.0 - 1e-12), 5.0, 0.6,
                        ControllerParams(law=law, boundary_layer=2.0))[0]
    assert edge == pytest.approx(reaching_law(SCALAR, b, 5.0, 0.6, ControllerParams(law=law))[0],
                                 rel=1e-9)


@pytest.mark.parametrize('law', LAWS)
def test_sampled_recursion_chatters_with_sgn_and_settles_in_the_layer(law: str) -> None:
    dt, k, lr = 0.01, 5.0, 0.6
    for n in (0.0, 1.0):
        prm = ControllerParams(law=law, boundary_layer=n, dt=dt)
        s, signs, mags = 0.3, [], []
        for _ in range(200):
            s = s + dt * reaching_law(SCALAR, s, k, lr, prm)[0]
            signs.append(math.copysign(1.0, s))
            mags.append(abs(s))
        flips = sum(a != b for a, b in zip(signs[100:], signs[101:]))
        if n == 0.0:   # sgn: the sign flips every period in a band of about dt (k R + l)
            assert flips >= 90 and min(mags[100:]) > 1e-4
        else:          # g dt <= 1: no overshoot; at least the contraction 1 - l dt / B
            assert flips == 0 and all(b <= a for a, b in zip(mags, mags[1:]))
            assert abs(s) < 1e-8


def _torque_steps(n: float) -> tuple[float, float]:
    """Return mean |tau_k - tau_k-1| and the final error: the circle at 10 ms, exact model."""
    prm = ControllerParams(boundary_layer=n, dt=0.01)
    circle = Circle(radius=2.0, speed=1.0)
    ref0 = circle.sample(0.0)
    x = (ref0.x + 0.02, ref0.y - 0.01, ref0.theta + 0.05, 1.0, 0.5)
    mem = initial_memory(ref0, prm)
    taus, err = [], 0.0
    for k in range(1000):
        ref = circle.sample(k * prm.dt)
        c = control(x, ref, mem, prm)
        taus.append((c.tau_r, c.tau_l))
        err = math.hypot(ref.x - x[0], ref.y - x[1])
        x = step(x, (c.vdot, c.wdot), prm.dt)
        mem = advance_memory(mem, c, prm.dt)
    tau = np.asarray(taus[500:])
    return float(np.mean(np.abs(np.diff(tau, axis=0)))), err


def test_closed_loop_at_10_ms_chatters_with_sgn_not_with_the_layer() -> None:
    sgn_steps, sgn_err = _torque_steps(0.0)
    layer_steps, layer_err = _torque_steps(1.0)
    assert sgn_steps > 0.05           # [N m] per period: the switching of l sgn(s)
    assert layer_steps < 0.01 * sgn_steps
    assert layer_err < 1e-6           # [m] converged


def test_batch_mixes_smc_with_smc_paper_which_ignores_it() -> None:
    circle = Circle(radius=2.0, speed=1.0, duration=3.0)
    pose, vel = (2.1, -0.05, math.pi / 2 + 0.1), (1.0, 0.5)
    specs = [RunSpec(ControllerParams(controller=c, boundary_layer=1.0, dt=0.01),
                     initial_pose=pose, initial_velocity=vel)
             for c in ('smc', 'smc-paper')]
    both = simulate(circle, specs, 3.0)
    for i in range(2):
        np.testing.assert_array_equal(both.state[i], simulate(circle, [specs[i]], 3.0).state[0])
    paper = simulate(circle, [RunSpec(ControllerParams(controller='smc-paper', dt=0.01),
                                      initial_pose=pose, initial_velocity=vel)], 3.0)
    np.testing.assert_array_equal(both.state[1], paper.state[0])
    plain = simulate(circle, [RunSpec(ControllerParams(dt=0.01), initial_pose=pose,
                                      initial_velocity=vel)], 3.0)
    assert not np.array_equal(both.state[0], plain.state[0])
