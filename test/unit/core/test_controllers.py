"""Controllers against mathematics: reaching laws, the 2x2 solve of (28), Lyapunov, limits."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from smc_tracker.core.controllers import (control, ControllerParams, CONTROLLERS, initial_memory,
                                          LAWS, reaching_law)
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.limits import LimitParams, SAT_DET, SAT_TAU, SAT_V, SAT_VDOT, SAT_W, SAT_WDOT
from smc_tracker.core.model import step
from smc_tracker.core.ops import NUMPY, SCALAR
from smc_tracker.core.references import Circle, condition1, Reference
from smc_tracker.core.simulate import RunSpec, simulate

SMC_KINDS = ('smc', 'smc-paper', 'smc-atan')
NO_DIST = DisturbanceParams(enabled=False)
OFF = LimitParams.off()


# ---------------------------------------------------------------- (c) reaching law (21)

def test_reaching_law_hand_values() -> None:
    """(18), (20) and the corrected (21) at hand-computed points (k = 5, l = 0.6)."""
    prop = ControllerParams(law='proposed')
    # s = 2: 2^0.3 = 1.23114, 2^0.2 = 1.14870, exp(-0.3 * 1.14870) = 0.70857,
    # P + (1 - P) 0.70857 = 0.79600 -> R = 1.54677 ; D = -(5 R + 0.6)
    d, r = reaching_law(SCALAR, 2.0, 5.0, 0.6, prop)
    assert r == pytest.approx(1.5467651255772203, rel=1e-12)
    assert d == pytest.approx(-8.333825627886101, rel=1e-12)
    # s = -0.5: R = 0.5^0.3 / (0.3 + 0.7 exp(-0.3 * 0.5^0.2)) = 0.96800, D = +5.43998
    d, r = reaching_law(SCALAR, -0.5, 5.0, 0.6, prop)
    assert r == pytest.approx(0.9679955271484647, rel=1e-12)
    assert d == pytest.approx(5.4399776357423235, rel=1e-12)
    # power rate (20): R = |s|^1.5 ; s = 0.5 -> 0.353553, D = -(5 * 0.353553 + 0.6)
    d, r = reaching_law(SCALAR, 0.5, 5.0, 0.6, ControllerParams(law='power'))
    assert r == pytest.approx(0.3535533905932738, rel=1e-12)
    assert d == pytest.approx(-2.367766952966369, rel=1e-12)
    # sign (18): R = 1, D = -(k + l) sgn(s)
    sgn = ControllerParams(law='sign')
    assert reaching_law(SCALAR, 3.0, 5.0, 0.6, sgn) == (-5.6, 1.0)
    assert reaching_law(SCALAR, -1e-9, 5.0, 0.6, sgn) == (5.6, 1.0)
    # on the surface the law is zero for every law
    for law in LAWS:
        assert reaching_law(SCALAR, 0.0, 5.0, 0.6, ControllerParams(law=law))[0] == 0.0


@pytest.mark.parametrize('law', LAWS)
def test_reaching_law_is_odd_and_opposes_s(law: str) -> None:
    prm = ControllerParams(law=law)
    s = np.concatenate([-np.logspace(-6, 3, 40), np.logspace(-6, 3, 40)])
    d, r = reaching_law(NUMPY, s, 5.0, 0.6, prm)
    assert np.all(d * s < 0.0)
    np.testing.assert_allclose(reaching_law(NUMPY, -s, 5.0, 0.6, prm)[0], -d, rtol=1e-15)
    assert np.all(r > 0.0)


def test_proposed_law_limits() -> None:
    """R -> |s|^a / P for large |s| and R -> |s|^a near 0 (docs/paper.md section 3)."""
    prm = ControllerParams(law='proposed')
    a, p = prm.alpha, prm.p
    # large |s|: exp(-0.3 * (1e10)^0.2) = exp(-30) ~ 1e-13
    _, r = reaching_law(SCALAR, 1e10, 1.0, 0.0, prm)
    assert r / (1e10 ** a / p) == pytest.approx(1.0, abs=1e-12)
    # small |s|: the ratio R / |s|^a tends to 1, monotonically
    small = (1e-2, 1e-6, 1e-12, 1e-20)
    ratios = [reaching_law(SCALAR, s, 1.0, 0.0, prm)[1] / s ** a for s in small]
    assert all(x > y for x, y in zip(ratios, ratios[1:]))
    assert ratios[-1] == pytest.approx(1.0, abs=1e-3)
    # R(s) lies between the two asymptotes everywhere
    s = np.logspace(-8, 8, 200)
    _, rr = reaching_law(NUMPY, s, 1.0, 0.0, prm)
    assert np.all(rr >= s ** a * (1 - 1e-12)) and np.all(rr <= s ** a / p * (1 + 1e-12))


# ------------------------------------------- (a) sdot along simulated runs equals the law

FD_POSES = [(0.0, 0.0, 0.0), (-1.0, 1.0, 1.0), (1.0, -2.0, 2.5), (3.0, 3.0, -2.0),
            (4.0, 0.0, 1.0), (2.5, 1.0, -0.3)]


def _sdot_errors(traj: Any, prm: ControllerParams, dt: float,
                 duration: float) -> tuple[np.ndarray, np.ndarray]:
    """
    Relative error |FD(s) - D| / (1 + |D|) per step (max of s1, s2) and the usable mask.

    FD(s)_k = (s_{k+1} - s_k) / dt between control steps; D_k is the reaching law at
    step k. Excluded: non-finite, determinant floor active or |det| < 0.1 (there
    the accelerations are so large that the O(dt) term swamps the comparison), a
    sign change of s1 or s2 within the step, and 2 pi wraps of theta_ca.
    """
    # six runs: on the float backend (the numbers of the numpy batch, half its CPU)
    res = simulate(traj, [RunSpec(prm, initial_pose=p, disturbance=NO_DIST) for p in FD_POSES],
                   duration, dt=dt, backend='scalar')
    s1, s2 = res.signals['s1'], res.signals['s2']
    d1, _ = reaching_law(NUMPY, s1, prm.k1, prm.l1, prm)
    d2, _ = reaching_law(NUMPY, s2, prm.k2, prm.l2, prm)
    fd1 = np.diff(s1, axis=1) / dt
    fd2 = np.diff(s2, axis=1) / dt
    sat = res.signals['saturation'][:, :-1].astype(int)
    det = res.signals['det'][:, :-1]
    with np.errstate(invalid='ignore'):
        ok = np.isfinite(fd1) & np.isfinite(fd2) & ((sat & SAT_DET) == 0) & (np.abs(det) > 0.1)
        ok &= np.sign(s1[:, 1:]) == np.sign(s1[:, :-1])
        ok &= np.sign(s2[:, 1:]) == np.sign(s2[:, :-1])
        ok &= np.abs(np.diff(s2, axis=1)) < 1.0
        err = np.maximum(np.abs(fd1 - d1[:, :-1]) / (1.0 + np.abs(d1[:, :-1])),
                         np.abs(fd2 - d2[:, :-1]) / (1.0 + np.abs(d2[:, :-1])))
    return err, ok


@pytest.mark.slow
@pytest.mark.parametrize('traj_name', ['condition1', 'circle'])
@pytest.mark.parametrize('controller', SMC_KINDS)
@pytest.mark.parametrize('law', LAWS)
def test_measured_sdot_equals_reaching_law(traj_name: str, controller: str, law: str) -> None:
    """
    No disturbance, limits off: FD of s between steps = D + O(dt), and the O(dt) is real.

    At dt = 1e-4 the error is small; halving dt halves it (ratio 2): a wrong
    derivative term or a wrong law would leave an error that does not shrink.
    """
    traj = condition1() if traj_name == 'condition1' else Circle()
    dt = 1e-4
    prm = ControllerParams(controller=controller, law=law, limits=OFF, dt=dt)
    ec, okc = _sdot_errors(traj, prm, dt, 0.1)
    ef, okf = _sdot_errors(traj, prm.with_(dt=dt / 2), dt / 2, 0.1)
    n = ec.shape[1]
    ef, okf = ef[:, ::2][:, :n], okf[:, ::2][:, :n]
    m = okc & okf
    assert m.mean() > 0.3, m.mean()   # enough steps remain to mean something
    assert np.percentile(ec[m], 95) < 0.1
    assert ec[m].max() < 0.5
    ratio = ec[m].sum() / ef[m].sum()
    assert 1.9 < ratio < 2.1, ratio
    assert 1.95 < np.median(ec[m] / ef[m]) < 2.05


# ------------------------------------------------ (b) the 2x2 solve, directly

def _random_case(rng: np.random.Generator) -> tuple[tuple[float, ...], Reference, float]:
    robot = (rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-math.pi, math.pi),
             rng.uniform(-2, 2), rng.uniform(-2, 2))
    ref = Reference(0.0, rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-math.pi, math.pi),
                    rng.uniform(-2, 2), rng.uniform(-1, 1), rng.uniform(-1, 1),
                    rng.uniform(-1, 1))
    return tuple(float(c) for c in robot), ref, float(rng.uniform(0.0, 0.5))


@pytest.mark.parametrize('controller', SMC_KINDS)
@pytest.mark.parametrize('law', LAWS)
def test_solved_accelerations_give_sdot_equal_d(controller: str, law: str,
                                                rng: np.random.Generator) -> None:
    """Check: sdot (central differences) along an exact tiny step with the commanded a is D."""
    prm = ControllerParams(controller=controller, law=law, limits=OFF)
    h = 1e-5  # [s]
    checked = 0
    for _ in range(150):
        robot, ref, d = _random_case(rng)
        if controller != 'smc':
            d = 0.0
        c = control(robot, ref, d, prm, SCALAR)
        if (c.saturation & SAT_DET) or abs(c.det) < 0.05:
            continue
        d1, _ = reaching_law(SCALAR, c.s1, prm.k1, prm.l1, prm)
        d2, _ = reaching_law(SCALAR, c.s2, prm.k2, prm.l2, prm)
        # second derivative of the aim-point offset along its filter
        d_dd = (prm.lookahead_time * math.copysign(1.0, ref.v) * ref.a - c.d_dot) \
            / prm.lookahead_filter if controller == 'smc' else 0.0
        s = []
        for sg in (1.0, -1.0):
            rb = step(robot, (c.vdot, c.wdot), sg * h)
            rr = step((ref.x, ref.y, ref.theta, ref.v, ref.w), (ref.a, ref.alpha), sg * h)
            dh = d + sg * h * c.d_dot + 0.5 * h * h * d_dd if controller == 'smc' else 0.0
            ch = control(rb, Reference(sg * h, *rr, ref.a, ref.alpha), dh, prm, SCALAR)
            s.append((ch.s1, ch.s2))
        sd1 = (s[0][0] - s[1][0]) / (2 * h)
        sd2 = (s[0][1] - s[1][1]) / (2 * h)
        assert abs(sd1 - d1) < 1e-5 * (1 + abs(d1)), (robot, ref, d, sd1, d1)
        assert abs(sd2 - d2) < 1e-4 * (1 + abs(d2)), (robot, ref, d, sd2, d2)
        checked += 1
    assert checked >= 90


def test_determinant_is_one_minus_ye_yp_over_rho2() -> None:
    """Determinant is 1 - y_e y_p / rho^2 (docs/paper.md 3); x_e^2 / rho^2 for the paper's aim."""
    prm = ControllerParams(controller='smc-paper', limits=OFF)
    ref = Reference(0.0, 3.0, 4.0, 0.2, 1.0, 0.0, 0.0, 0.0)
    c = control((0.0, 0.0, 0.0, 0.5, 0.1), ref, 0.0, prm, SCALAR)
    assert (c.xe, c.ye) == (pytest.approx(3.0), pytest.approx(4.0))
    assert c.det == pytest.approx(9.0 / 25.0, rel=1e-12)
    # reference exactly beside the robot: singular; the paper's law gives no finite command
    c = control((0.0, 0.0, 0.0, 0.5, 0.1), ref._replace(x=0.0), 0.0, prm, SCALAR)
    assert c.det == pytest.approx(0.0, abs=1e-15)
    assert not (math.isfinite(c.vdot) and math.isfinite(c.wdot))
    # the regularised law floors it, says so and stays finite
    c = control((0.0, 0.0, 0.0, 0.5, 0.1), ref._replace(x=0.0), 0.0,
                ControllerParams(limits=OFF), SCALAR)
    assert c.saturation & SAT_DET
    assert math.isfinite(c.vdot) and math.isfinite(c.wdot)


# ------------------------------------------------ (d) Lyapunov V = S^T S / 2

def _grid(ref0: Reference) -> list[tuple[float, float, float]]:
    """
    120 starts given by their posture error (x_e, y_e, th_e) to the reference at t = 0.

    Includes the robot on the reference (0, 0, 0), facing away (th_e = pi) and the
    reference exactly beside it (x_e = 0, y_e != 0).
    """
    out = []
    for xe in (-3.0, -1.0, 0.0, 1.0, 3.0):
        for ye in (-2.0, 0.0, 0.5, 2.0):
            for the in (0.0, math.pi / 2, -math.pi / 2, math.pi, 2.5, -1.0):
                thc = ref0.theta - the
                c, s = math.cos(thc), math.sin(thc)
                out.append((ref0.x - (c * xe - s * ye), ref0.y - (s * xe + c * ye), thc))
    return out


def _grid_runs(traj: Any, prm: ControllerParams, dt: float, duration: float,
               signals: tuple[str, ...]) -> Any:
    poses = _grid(traj.sample(0.0))
    assert len(poses) >= 100
    e0 = [(0.0, 0.0, 0.0), (0.0, 2.0, math.pi), (0.0, -2.0, 0.0)]
    assert all(any(np.allclose(_err(traj, p), e) for p in poses) for e in e0)
    res = simulate(traj, [RunSpec(prm, initial_pose=p, disturbance=NO_DIST) for p in poses],
                   duration, dt=dt, signals=signals)   # the signals the test reads
    return poses, res


@pytest.mark.slow
@pytest.mark.parametrize('traj_name', ['condition1', 'circle'])
@pytest.mark.parametrize('law', LAWS)
def test_lyapunov_vdot_negative_along_runs(traj_name: str, law: str) -> None:
    """
    Vdot = S^T Sdot < 0 wherever S != 0 (no disturbance, limits off): (31).

    Sdot is measured by central differences of S along an exact tiny motion of
    robot, reference and aim-point memory under the commanded accelerations,
    at the grid starts and at states along the closed-loop runs from them
    (every 20th step). States where the determinant floor is active are
    counted and excluded: there the law does not claim (31).
    """
    traj = condition1() if traj_name == 'condition1' else Circle()
    dt = 1e-3
    # the tracking law alone: rest_radius = 0 keeps the parking law of a resting
    # reference out (it has its own Lyapunov test in test_rest.py)
    prm = ControllerParams(law=law, limits=OFF, dt=dt, rest_radius=0.0)
    poses, res = _grid_runs(traj, prm, dt, 1.0, ('d_dot',))
    h = 1e-6  # [s]
    checked = floored = 0
    worst = -math.inf
    for i in range(len(poses)):
        d = initial_memory(traj.sample(0.0), prm).d
        for k in range(0, len(res.t) - 1, 20):
            x = tuple(float(c) for c in res.state[i, k])
            if not all(map(math.isfinite, x)) or max(abs(x[3]), abs(x[4])) > 1e3:
                break
            ref = Reference(*(float(c) for c in res.ref[k]))
            if k:
                d = float(res.signals['d_dot'][i, :k].sum() * dt + initial_memory(
                    traj.sample(0.0), prm).d)
            c = control(x, ref, d, prm, SCALAR)
            if c.saturation & SAT_DET:
                floored += 1
                continue
            s_norm = math.hypot(c.s1, c.s2)
            if s_norm < 1e-6:
                continue
            d_dd = (prm.lookahead_time * math.copysign(1.0, ref.v) * ref.a - c.d_dot) \
                / prm.lookahead_filter
            sv = []
            for sg in (1.0, -1.0):
                rb = step(x, (c.vdot, c.wdot), sg * h)
                rr = step((ref.x, ref.y, ref.theta, ref.v, ref.w), (ref.a, ref.alpha), sg * h)
                dh = d + sg * h * c.d_dot + 0.5 * h * h * d_dd
                ch = control(rb, Reference(ref.t + sg * h, *rr, ref.a, ref.alpha), dh, prm,
                             SCALAR)
                sv.append((ch.s1, ch.s2))
            if abs(sv[0][1] - sv[1][1]) > math.pi:  # theta_ca wrapped inside the stencil
                continue
            vdot = (c.s1 * (sv[0][0] - sv[1][0]) + c.s2 * (sv[0][1] - sv[1][1])) / (2 * h)
            worst = max(worst, vdot / s_norm)
            assert vdot < 0.0, (poses[i], k * dt, c.s1, c.s2, vdot)
            checked += 1
    assert checked > 2000, checked
    # the floor is the exception, not the rule (measured: a few percent of the states)
    assert floored < 0.25 * (checked + floored), (floored, checked)
    assert worst < 0.0


@pytest.mark.slow
@pytest.mark.parametrize('traj_name', ['condition1', 'circle'])
@pytest.mark.parametrize('law', LAWS)
def test_lyapunov_discrete_decrease_with_default_limits(traj_name: str, law: str) -> None:
    """
    V decreases between control steps where the exact law is applied (default limits).

    Checked on every step where no limit and no floor acts within one step of it,
    |S| is outside the chattering band 2 dt max_i (k_i R(s_i) + l_i) and theta_ca
    does not wrap by 2 pi. With limits off the exact law can command unbounded
    accelerations (reference behind and beside the robot: |v| over 200 m/s within
    0.5 s), where a 1 ms hold no longer realises (31): that case is covered in
    continuous time by test_lyapunov_vdot_negative_along_runs.
    """
    traj = condition1() if traj_name == 'condition1' else Circle()
    dt = 1e-3
    prm = ControllerParams(law=law, dt=dt, rest_radius=0.0)  # the tracking law alone
    poses, res = _grid_runs(traj, prm, dt, 3.0, ('s1', 's2', 'saturation', 'theta_ca'))
    s1, s2 = res.signals['s1'], res.signals['s2']
    v = 0.5 * (s1 * s1 + s2 * s2)
    _, r1 = reaching_law(NUMPY, s1, prm.k1, prm.l1, prm)
    _, r2 = reaching_law(NUMPY, s2, prm.k2, prm.l2, prm)
    band = 2.0 * dt * np.maximum(prm.k1 * r1 + prm.l1, prm.k2 * r2 + prm.l2)
    sat = res.signals['saturation'].astype(int) != 0
    near = sat.copy()
    near[:, 1:] |= sat[:, :-1]
    near[:, :-1] |= sat[:, 1:]
    wrap = np.abs(np.diff(res.signals['theta_ca'], axis=1)) > math.pi
    with np.errstate(invalid='ignore'):
        dv = np.diff(v, axis=1)
        check = (~near[:, :-1] & ~near[:, 1:] & (np.sqrt(2 * v[:, :-1]) > band[:, :-1])
                 & ~wrap & np.isfinite(dv))
    assert np.isfinite(res.state).all()
    # (measured with limits.a_lat_max 6 m/s^2: 14.6 % on condition1 with the proposed law)
    assert check.sum() > 0.12 * check.size
    bad = check & (dv >= 0.0)
    i, k = np.nonzero(bad)
    # measured: 0 steps against the resting reference; against the circle up to 27 of
    # ~114,000 checked steps (sign law), in 3-4 of the 120 runs, where the 1 ms hold of
    # large accelerations overshoots (31). Bound: one step in a thousand.
    limit = 0 if traj_name == 'condition1' else int(1e-3 * check.sum())
    assert bad.sum() <= limit, (f'V grew on {bad.sum()} of {check.sum()} checked steps in '
                                f'{len(set(i))} runs; first: start {poses[i[0]]}, '
                                f't = {k[0] * dt} s' if bad.any() else '')


def _err(traj: Any, pose: tuple[float, float, float]) -> tuple[float, float, float]:
    r = traj.sample(0.0)
    xe, ye, the = (float(c) for c in
                   control((*pose, 0.0, 0.0), r, 0.0, ControllerParams(), SCALAR)[6:9])
    return xe, ye, abs(the) if abs(abs(the) - math.pi) < 1e-9 else the


# ------------------------------------------------ (e) float and numpy backends agree

@pytest.mark.parametrize('controller', CONTROLLERS)
@pytest.mark.parametrize('law', LAWS)
@pytest.mark.parametrize('limits', ['on', 'off'])
def test_scalar_and_numpy_backends_agree(controller: str, law: str, limits: str,
                                         rng: np.random.Generator) -> None:
    prm = ControllerParams(controller=controller, law=law,
                           limits=LimitParams() if limits == 'on' else OFF)
    n = 60
    cases = [_random_case(rng) for _ in range(n)]
    robot = tuple(np.array([c[0][j] for c in cases]) for j in range(5))
    ref = Reference(*(np.array([getattr(c[1], f) for c in cases]) for f in Reference._fields))
    mem = np.array([c[2] if controller == 'smc' else 0.0 for c in cases])
    batch = control(robot, ref, mem, prm, NUMPY)
    for i, (rb, rf, d) in enumerate(cases):
        one = control(rb, rf, d if controller == 'smc' else 0.0, prm, SCALAR)
        for name, a, b in zip(one._fields, one, batch):
            bi = float(np.asarray(b)[i]) if np.ndim(b) else float(b)
            a = float(a)
            if math.isfinite(a) or math.isfinite(bi):
                assert bi == pytest.approx(a, rel=1e-9, abs=1e-9), (name, i)


# ------------------------------------------------ (f) limits

@pytest.mark.parametrize('controller', CONTROLLERS)
def test_limits_respected_and_reported(controller: str, rng: np.random.Generator) -> None:
    lim = LimitParams()
    prm = ControllerParams(controller=controller, limits=lim)
    free = prm.with_(limits=OFF)
    hits = 0
    for _ in range(300):
        robot, ref, d = _random_case(rng)
        robot = (*robot[:3], rng.uniform(-lim.v_max, lim.v_max),
                 rng.uniform(-lim.w_max, lim.w_max))
        ref = ref._replace(x=ref.x * 3, y=ref.y * 3, v=ref.v * 3)  # large errors: limits bite
        d = d if controller == 'smc' else 0.0
        c = control(robot, ref, d, prm, SCALAR)
        u = control(robot, ref, d, free, SCALAR)
        assert math.isfinite(c.vdot) and math.isfinite(c.wdot)
        eps = 1e-9
        assert abs(c.vdot) <= lim.vdot_max + eps
        assert abs(c.wdot) <= lim.wdot_max + eps
        assert abs(robot[3] + prm.dt * c.vdot) <= lim.v_max + eps
        assert abs(robot[4] + prm.dt * c.wdot) <= lim.w_max + eps
        assert max(abs(c.tau_r), abs(c.tau_l)) <= lim.tau_max + eps
        bits = int(c.saturation) & ~SAT_DET
        assert (int(c.saturation) & SAT_DET) == (int(u.saturation) & SAT_DET)
        if bits == 0:
            assert (c.vdot, c.wdot) == (pytest.approx(u.vdot), pytest.approx(u.wdot))
        else:
            hits += 1
        if (c.vdot, c.wdot) != (pytest.approx(u.vdot), pytest.approx(u.wdot)):
            assert bits != 0
        if abs(u.vdot) > lim.vdot_max:
            assert bits & SAT_VDOT
        if abs(u.wdot) > lim.wdot_max:
            assert bits & SAT_WDOT
        if max(abs(u.tau_r), abs(u.tau_l)) > lim.tau_max:
            assert bits & (SAT_TAU | SAT_VDOT | SAT_WDOT | SAT_V | SAT_W)
    assert hits > 30


def test_velocity_limit_bits() -> None:
    """At v = v_max a forward push is cut to zero and flagged; braking is allowed."""
    lim = LimitParams()
    prm = ControllerParams(controller='kanayama', limits=lim)
    ahead = Reference(0.0, 10.0, 0.0, 0.0, 6.0, 0.0, 0.0, 0.0)
    c = control((0.0, 0.0, 0.0, lim.v_max, 0.0), ahead, 0.0, prm, SCALAR)
    assert c.vdot == pytest.approx(0.0, abs=1e-12) and c.saturation & SAT_V
    behind = ahead._replace(x=-10.0, v=0.0)
    c = control((0.0, 0.0, 0.0, lim.v_max, 0.0), behind, 0.0, prm, SCALAR)
    assert c.vdot < 0.0 and not c.saturation & SAT_V
    c = control((0.0, 0.0, 0.0, 0.0, lim.w_max), ahead._replace(y=10.0), 0.0, prm, SCALAR)
    assert c.wdot <= 1e-12 and c.saturation & SAT_W
