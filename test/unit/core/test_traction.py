"""
Limits a robot can obey (docs/design.md section 5): traction check, joint friction F of (7).

- the shipped default limits against the traction of the default robot, computed by hand;
- :func:`traction_excess` names each limit beyond traction and only those;
- F of (7) and the computed torque tau = H a + F, by hand;
- a simulated plant with joint friction: compensated exactly it moves as the frictionless
  robot does, uncompensated it does not;
- the rest, park and hold laws under the default torque limit with a plant whose mass and
  inertia are 20 % above the model's and which has joint friction.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from smc_tracker.analysis.park_hold import DISTRIBUTIONS, hold_check
from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.limits import apply_limits, LimitParams, traction_excess, traction_warning
from smc_tracker.core.model import (accel_from_torque, friction_torque, plant_accel,
                                    RobotParams, torque_from_accel)
from smc_tracker.core.ops import SCALAR
from smc_tracker.core.references import Circle
from smc_tracker.core.simulate import RunSpec, simulate
from smc_tracker.params.schema import defaults

FRICTION = {'friction_viscous': 0.005, 'friction_coulomb': 0.02}   # [N m s/rad], [N m]


def test_default_limits_within_the_traction_of_the_default_robot() -> None:
    rob, lim = RobotParams(), LimitParams()
    per_wheel = 10.0 * 9.81 * 0.8 / 2.0                 # 39.24 N
    assert lim.tau_max <= 0.05 * per_wheel              # 1.962 N m
    assert lim.vdot_max <= 0.8 * 9.81                   # 7.848 m/s^2
    assert lim.wdot_max <= 2.0 * per_wheel * 0.2 / 0.3  # 52.32 rad/s^2
    # the torque limit also covers the acceleration limits
    assert max(torque_from_accel(lim.vdot_max, 0.0, rob)) <= lim.tau_max
    assert max(torque_from_accel(0.0, lim.wdot_max, rob)) <= lim.tau_max
    assert traction_excess(lim, rob) == ()
    assert traction_warning(lim, rob) == ''
    flat = defaults('smc_controller')
    assert (flat['limits.tau_max'], flat['limits.vdot_max'], flat['robot.mu']) == (1.8, 7.0, 0.8)


def test_traction_excess_names_each_limit_beyond_traction() -> None:
    rob = RobotParams()
    out = traction_excess(LimitParams.experiment(), rob)
    # the experiment's limits: beyond traction, and no lateral limit (off)
    assert [m.split(' ')[0] for m in out] == ['limits.tau_max', 'limits.vdot_max',
                                              'limits.wdot_max', 'limits.a_lat_max']
    assert '> 1.96 N m' in out[0] and '> 7.85 m/s^2' in out[1] and '> 52.3 rad/s^2' in out[2]
    # only the one beyond: 2 N m > 1.962, the others within
    one = traction_excess(LimitParams(tau_max=2.0), rob)
    assert len(one) == 1 and one[0].startswith('limits.tau_max = 2 N m')
    # a limit that is off asks for any force
    assert traction_excess(LimitParams(vdot_max=0.0), rob)[0].startswith(
        'limits.vdot_max = off (0)')
    # more mass or more friction: more traction
    assert traction_excess(LimitParams(tau_max=2.0), RobotParams(mu=0.9)) == ()
    line = traction_warning(LimitParams.experiment(), rob)
    assert '\n' not in line
    for name in ('robot.mass', 'robot.mu', 'limits.tau_max', 'limits.vdot_max',
                 'limits.wdot_max'):
        assert name in line


def test_friction_torque_by_hand() -> None:
    p = RobotParams(**FRICTION)
    # v = 1 m/s, w = 0.5 rad/s: phi_R = (1 + 0.1) / 0.05 = 22, phi_L = 18 rad/s
    fr, fl = friction_torque(1.0, 0.5, p)
    assert fr == pytest.approx(0.005 * 22.0 + 0.02)
    assert fl == pytest.approx(0.005 * 18.0 + 0.02)
    # below PHI_EPS = 0.05 rad/s the Coulomb term is linear: phi_R = 0.025 rad/s -> f_c / 2
    fr, fl = friction_torque(0.00125, 0.0, p)
    assert fr == pytest.approx(0.005 * 0.025 + 0.01) and fl == fr
    assert friction_torque(-1.0, -0.5, p) == pytest.approx((-0.13, -0.11))
    assert friction_torque(1.0, 0.5, RobotParams()) == (0.0, 0.0)
    # the plant: zdot = H^-1 (tau - F)
    vd, wd = plant_accel(1.0, 0.5, 1.0, 0.5, p)
    assert (vd, wd) == pytest.approx(accel_from_torque(1.0 - 0.13, 0.5 - 0.11, p))


def test_computed_torque_adds_the_friction_and_the_cut_keeps_it() -> None:
    rob = RobotParams(**FRICTION)
    prm = ControllerParams(robot=rob, limits=LimitParams(0.0, 0.0, 0.0, 0.0, 1.8))
    v, w = 1.0, 0.5
    fr, fl = 0.13, 0.11
    vdot, wdot, tr, tl, sat = apply_limits(SCALAR, 0.5, 1.0, v, w, prm)
    h_r, h_l = torque_from_accel(0.5, 1.0, rob)
    assert (tr, tl) == pytest.approx((h_r + fr, h_l + fl)) and sat == 0
    assert (vdot, wdot) == pytest.approx((0.5, 1.0), abs=1e-12)
    # beyond the torque limit: both torques scaled, the accelerations those of the cut torques
    vdot, wdot, tr, tl, sat = apply_limits(SCALAR, 6.0, 30.0, v, w, prm)
    assert max(abs(tr), abs(tl)) == pytest.approx(1.8) and sat != 0
    assert (vdot, wdot) == pytest.approx(accel_from_torque(tr - fr, tl - fl, rob))


def test_plant_friction_compensated_moves_as_the_frictionless_robot() -> None:
    circle = Circle(radius=1.0, speed=1.0, duration=3.0)
    r0 = circle.sample(0.0)
    pose = (r0.x, r0.y, r0.theta)
    off = DisturbanceParams(enabled=False)
    plant = RobotParams(**FRICTION)
    off_lim = LimitParams.off()   # a torque cut would spend torque on the friction
    base = RunSpec(ControllerParams(limits=off_lim), pose, disturbance=off)
    comp = RunSpec(ControllerParams(robot=plant, limits=off_lim), pose, disturbance=off,
                   plant=plant)
    raw = RunSpec(ControllerParams(limits=off_lim), pose, disturbance=off, plant=plant)
    res = simulate(circle, [base, comp, raw], 2.0, signals=('tau_r',))
    st = res.state
    assert np.max(np.abs(st[1] - st[0])) < 1e-9
    # the compensating run's torques are higher by F of the motion
    assert np.all(res.signals['tau_r'][1, 500:] > res.signals['tau_r'][0, 500:] + 0.1)
    lag = np.hypot(st[2, :, 0] - st[0, :, 0], st[2, :, 1] - st[0, :, 1])
    assert lag.max() > 1e-4


@pytest.mark.parametrize('name', ['bay', 'parking'])
def test_rest_laws_hold_with_a_heavier_plant_and_friction(name: str) -> None:
    """Mass and inertia 20 % above the model, joint friction uncompensated, tau_max 1.8 N m."""
    plant = RobotParams(mass=12.0, inertia=0.36, **FRICTION)
    r = hold_check(name, 0.01, DISTRIBUTIONS, range(6), plant=plant)
    assert r.passed.all(), list(zip(r.seeds, r.pos_max, r.head_max, r.swing_max))
    assert math.isfinite(float(r.pos_max.max()))
