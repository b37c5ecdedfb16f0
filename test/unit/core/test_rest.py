"""
Stop, hold, halt and reverse (docs/design.md section 4), checked against mathematics.

- the parking law: Vdot = -gamma rho^2 cos^2(a) - k a^2 (finite differences of V
  along the kinematic motion it commands);
- its velocity loop: the measured sdot equals -kv s - l sat(s / B);
- the mirrored frame: reversing is the forward law of the mirrored robot;
- and the closed-loop figures of the issue (test/support/rest_checks.py computes them).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import rest_checks
from smc_tracker.core.controllers import control, ControllerParams, initial_memory, Memory
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.limits import LimitParams
from smc_tracker.core.model import step
from smc_tracker.core.ops import NUMPY, SCALAR
from smc_tracker.core.references import Circle, condition1, condition2, parking, Reference
from smc_tracker.core.rest import MODE_HELD, MODE_PARK, MODE_TRACK, parking_velocity
from smc_tracker.core.simulate import RunSpec, simulate

OFF = LimitParams.off()
REST = Reference(0.0, 0.3, -0.2, 0.4, 0.0, 0.0, 0.0, 0.0)


def _wrap(a: float) -> float:
    return math.remainder(a, 2.0 * math.pi)


def test_parking_law_lyapunov_derivative(rng: np.random.Generator) -> None:
    """V along the commanded kinematic motion decreases as -gamma rho^2 cos^2 a - k a^2."""
    prm = ControllerParams()
    h = 1e-6  # [s]
    checked = 0
    for _ in range(400):
        rho = rng.uniform(0.02, 2.0)
        ang = rng.uniform(-math.pi, math.pi)
        th = rng.uniform(-math.pi, math.pi)
        robot = (REST.x - rho * math.cos(ang), REST.y - rho * math.sin(ang), th, 0.0, 0.0)
        for frame in (1, -1):
            v_c, w_c, v0 = parking_velocity(robot, REST, frame, prm)
            vals = []
            for sg in (1.0, -1.0):
                # exact unicycle motion with (v_c, w_c) held for sg * h
                x = step((*robot[:3], v_c, w_c), (0.0, 0.0), sg * h)
                vals.append(parking_velocity((*x[:3], 0.0, 0.0), REST, frame, prm)[2])
            if abs(vals[0] - vals[1]) > 1.0:   # an angle wrapped inside the stencil
                continue
            vdot = (vals[0] - vals[1]) / (2 * h)
            # the angles in the working frame
            psi = math.atan2(REST.y - robot[1], REST.x - robot[0])
            a = _wrap(psi - th - (math.pi if frame < 0 else 0.0))
            want = -prm.rest_k_rho * rho * rho * math.cos(a) ** 2 - prm.rest_k_alpha * a * a
            assert vdot == pytest.approx(want, rel=1e-5, abs=1e-7), (robot, frame)
            assert vdot <= 1e-9
            assert v0 >= 0.0
            checked += 1
    assert checked > 700


def test_parking_velocity_loop_sdot_is_the_law(rng: np.random.Generator) -> None:
    """No disturbance, limits off: sdot of s = v_c - v along the commanded motion."""
    prm = ControllerParams(limits=OFF, hold_radius=1e-9)  # exact feed-forward
    h = 1e-6
    checked = 0
    for _ in range(200):
        rho = rng.uniform(0.1, 0.9)
        ang = rng.uniform(-math.pi, math.pi)
        robot = (REST.x - rho * math.cos(ang), REST.y - rho * math.sin(ang),
                 rng.uniform(-math.pi, math.pi), rng.uniform(-1, 1), rng.uniform(-1, 1))
        mem = Memory(0.0, MODE_PARK, int(rng.choice([1, -1])))
        c = control(robot, REST, mem, prm, SCALAR)
        if c.mode != MODE_PARK or c.direction != mem.direction:
            continue
        s = []
        for sg in (1.0, -1.0):
            x = step(robot, (c.vdot, c.wdot), sg * h)
            cx = control(x, REST, mem, prm, SCALAR)
            s.append((cx.s1, cx.s2))
        sd1 = (s[0][0] - s[1][0]) / (2 * h)
        sd2 = (s[0][1] - s[1][1]) / (2 * h)
        b1, b2 = 4.0 * prm.l1 * prm.dt, 4.0 * prm.l2 * prm.dt   # the default layers
        d1 = -prm.rest_kv * c.s1 - prm.l1 * max(-1.0, min(1.0, c.s1 / b1))
        d2 = -prm.rest_kw * c.s2 - prm.l2 * max(-1.0, min(1.0, c.s2 / b2))
        assert sd1 == pytest.approx(d1, rel=1e-4, abs=1e-5)
        assert sd2 == pytest.approx(d2, rel=1e-4, abs=1e-5)
        checked += 1
    assert checked > 80   # the others switched frame (V smaller by rest_switch)


@pytest.mark.parametrize('controller', ['smc', 'kanayama'])
def test_reversing_is_the_forward_law_of_the_mirrored_robot(controller: str,
                                                            rng: np.random.Generator) -> None:
    prm = ControllerParams(controller=controller, limits=OFF)
    for _ in range(100):
        robot = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-3, 3),
                 rng.uniform(-1, 0), rng.uniform(-1, 1))
        ref = Reference(0.0, rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-3, 3),
                        rng.uniform(-2, -0.1), rng.uniform(-1, 1), rng.uniform(-1, 1),
                        rng.uniform(-1, 1))
        d = float(rng.uniform(0.0, 0.3)) if controller == 'smc' else 0.0
        back = control(robot, ref, Memory(d, MODE_TRACK, -1), prm, SCALAR)
        assert back.direction == -1
        m_robot = (*robot[:2], robot[2] + math.pi, -robot[3], robot[4])
        m_ref = ref._replace(theta=ref.theta + math.pi, v=-ref.v, a=-ref.a)
        fwd = control(m_robot, m_ref, Memory(d, MODE_TRACK, 1), prm, SCALAR)
        assert fwd.direction == 1
        assert back.vdot == pytest.approx(-fwd.vdot, rel=1e-9, abs=1e-9)
        assert back.wdot == pytest.approx(fwd.wdot, rel=1e-9, abs=1e-9)
        assert (back.s1, back.s2) == (pytest.approx(fwd.s1), pytest.approx(fwd.s2))


def test_travel_direction_follows_v_r_and_a_r_at_a_cusp() -> None:
    prm = ControllerParams()
    robot = (0.0, 0.0, 0.0, 0.0, 0.0)
    cusp = Reference(0.0, 0.1, 0.0, 0.0, 0.0, 0.0, -0.5, 0.0)   # v_r = 0, about to reverse
    assert control(robot, cusp, Memory(0.0, MODE_TRACK, 1), prm).direction == -1
    assert control(robot, cusp._replace(a=0.5), Memory(0.0, MODE_TRACK, -1),
                   prm).direction == 1
    moving = cusp._replace(v=-1.0, a=0.0)
    assert initial_memory(moving, prm).direction == -1


@pytest.mark.parametrize('controller', ['smc-paper', 'smc-atan'])
def test_published_laws_keep_the_paper_behaviour(controller: str) -> None:
    """No parking, no mirrored frame for the laws kept as published."""
    prm = ControllerParams(controller=controller)
    c = control((0.1, 0.0, 0.0, 0.0, 0.0), REST, Memory(0.0, MODE_TRACK, 1), prm)
    assert (c.mode, c.direction) == (MODE_TRACK, 1)
    rev = REST._replace(v=-1.0)
    assert control((0.1, 0.0, 0.0, 0.0, 0.0), rev, 0.0, prm).direction == 1


def test_rest_modes_agree_between_backends(rng: np.random.Generator) -> None:
    prm = ControllerParams()
    n = 80
    robots = [(REST.x + rng.uniform(-0.02, 0.02), REST.y + rng.uniform(-0.02, 0.02),
               REST.theta + rng.uniform(-0.05, 0.05), rng.uniform(-1, 1), rng.uniform(-1, 1))
              for _ in range(n)]
    mems = [Memory(0.0, int(rng.integers(0, 3)), int(rng.choice([1, -1]))) for _ in range(n)]
    batch = control(tuple(np.array([r[j] for r in robots]) for j in range(5)), REST,
                    Memory(np.zeros(n), np.array([m.mode for m in mems]),
                           np.array([m.direction for m in mems])), prm, NUMPY)
    modes = set()
    for i, (rb, m) in enumerate(zip(robots, mems)):
        one = control(rb, REST, m, prm, SCALAR)
        modes.add(one.mode)
        for name, a, b in zip(one._fields, one, batch):
            bi = float(np.asarray(b)[i]) if np.ndim(b) else float(b)
            assert bi == pytest.approx(float(a), rel=1e-9, abs=1e-9), (name, i)
    assert modes >= {MODE_PARK, MODE_HELD}


@pytest.mark.slow
def test_hold_does_not_chatter() -> None:
    """Held without disturbance: velocities die out and the torque does not switch sign."""
    spec = RunSpec(ControllerParams(), initial_pose=(0.2, 0.05, 0.3),
                   disturbance=DisturbanceParams(enabled=False))
    res = simulate(condition1((0.0, 0.0, 0.0), 10.0), [spec], 5.0, backend='scalar')
    mode = res.signals['mode'][0]
    held = np.nonzero(mode == MODE_HELD)[0]
    assert held.size > 1000 and held[0] < 3500
    st = res.state[0]
    assert np.abs(st[-1, 3]) < 1e-4 and np.abs(st[-1, 4]) < 1e-4
    tau = res.signals['tau_r'][0, held[0]:]
    flips = np.sum(np.diff(np.sign(tau[np.abs(tau) > 1e-9])) != 0)
    assert flips < 0.01 * tau.size, flips


@pytest.mark.slow
@pytest.mark.parametrize('controller', ['smc', 'kanayama'])
@pytest.mark.parametrize('name', ['condition2', 'circle'])
def test_end_of_trajectory_rests_without_loops(name: str, controller: str) -> None:
    traj = condition2() if name == 'condition2' else Circle()
    r = rest_checks.end_of_trajectory(traj, name, controller)
    assert r.pos_at_3s < 0.01 and r.head_at_3s < 0.02, r
    assert r.pos_max_3_10 < 0.01 and r.head_max_3_10 < 0.02, r
    assert r.path_after <= 2.0 * r.overshoot + 0.05, r
    assert set(r.modes) >= {MODE_TRACK, MODE_HELD}


@pytest.mark.slow
@pytest.mark.parametrize('controller', ['smc', 'kanayama'])
def test_end_state_grid_rests_within_five_seconds(controller: str) -> None:
    g = rest_checks.end_state_grid(controller)
    assert g['runs'] >= 200
    assert g['rested'] == g['runs'], g
    assert g['worst_pos_m'] < 0.01 and g['worst_heading_rad'] < 0.02


@pytest.mark.slow
@pytest.mark.parametrize('offset', [(0.0, 0.0, 0.0), (1.0, -1.0, 0.5)])
def test_halt_track(offset: tuple[float, float, float]) -> None:
    h = rest_checks.halt_run(offset)
    assert h['halt_ref_speed_max'] == 0.0 and h['halt_ref_headings'] == 1.0
    assert h['halt_err_max_m'] < 0.01
    assert h['rms_second_half_m'] < 1e-3, h


@pytest.mark.slow
@pytest.mark.parametrize('controller', ['smc', 'kanayama'])
def test_reversing_parking_manoeuvre(controller: str) -> None:
    r = rest_checks.reverse_run(controller)
    assert r['reversing_steps'] > 3000      # the reverse arc is driven backwards
    assert r['rms_m'] < 5e-3 and r['final_m'] < 5e-3, r
    assert r['final_heading_rad'] < 0.02 and r['heading_max_rad'] < 0.2, r


@pytest.mark.slow
def test_parking_reference_tracked_backwards_at_100hz() -> None:
    """The same manoeuvre at a 100 Hz control period (a robot's rate) stays on track."""
    traj = parking()
    spec = RunSpec(ControllerParams(dt=0.01), disturbance=DisturbanceParams(seed=3))
    res = simulate(traj, [spec], traj.duration + 1.0, 0.01, backend='scalar')
    err = np.hypot(res.state[0, :, 0] - res.ref[:, 1], res.state[0, :, 1] - res.ref[:, 2])
    assert np.sqrt(np.mean(err ** 2)) < 0.01
    assert (res.signals['direction'][0] < 0).any()
