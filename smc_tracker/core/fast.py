"""
Optional compiled kernel of the batched simulation (numba; the ``fast`` extra).

:func:`simulate_fast` takes the inputs of
:func:`smc_tracker.core.simulate.simulate` and returns the same
:class:`~smc_tracker.core.simulate.SimResult`; the numpy path stays the
reference and ``test/test_fast_kernel.py`` checks that the two agree to
1e-12 (absolute, every state and recorded signal). What numpy computes once
per call stays in numpy: the reference sampled at k dt (one table, shared or
one column per run), the disturbance table
(:func:`~smc_tracker.core.simulate._disturbance_table`) and the runs'
parameters (one column per run). The kernel then runs the control law of
:mod:`smc_tracker.core.controllers`, the limits, the actuation delay and the
RK4 step of :mod:`smc_tracker.core.model` run by run, with the same
operations in the same order as the numpy code (equation numbers of the
paper at the code).

Covered: controllers ``smc`` (reaching laws ``sign`` (18), ``power`` (20),
``proposed`` (21), mixed in one batch) and ``kanayama``; limits on or off;
the look-ahead aim point, the arrival disc and the determinant floor; the
tracking, parking and hold modes and reversing (docs/design.md section 4);
``delay_steps``; every disturbance; ``yaw_through_quaternion``; ``record``
and ``signals``; a reference of arrays (one column per run, as the tune's
multiplexed trajectory). Refused with a ValueError naming it: the
controllers ``smc-paper`` and ``smc-atan``, and any parameter or RunSpec
field the kernel does not know (a field added later is refused, never
ignored).

Agreement is to rounding, not to the bit: on AVX-512 machines numpy's
float64 ``exp``, ``arctan2`` and ``power`` (SIMD) and libm's (the kernel's)
differ in the last bit for a few per cent of the arguments (``sin``,
``cos`` and ``sqrt`` agree exactly). The step loop keeps those differences
at rounding level on the test batch; a sign-switching law can still amplify
them over long runs.

Without numba the module imports and :func:`simulate_fast` raises a
RuntimeError that names the extra; nothing else changes.
"""

from __future__ import annotations

from dataclasses import fields
import importlib
import math
from typing import Any, Callable, cast, Sequence, TypeVar

import numpy as np

from smc_tracker.core.controllers import (ControllerParams, LAWS, LimitParams, REST_EPS,
                                          SAT_DET, SAT_TAU, SAT_V, SAT_VDOT, SAT_W, SAT_WDOT)
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.model import RobotParams
from smc_tracker.core.references import Trajectory
from smc_tracker.core.simulate import (checked_signals, control_period, RunSpec,
                                       shared_tables, SIGNALS, SimResult)


def _import_numba() -> Any:
    """Return the numba module, or None without the optional extra (``smc_tracker[fast]``)."""
    try:
        return importlib.import_module('numba')
    except ImportError:  # pragma: no cover - exercised only without the extra
        return None


numba: Any = _import_numba()

__all__ = ['simulate_fast', 'available', 'CONTROLLERS_FAST', 'PARAM_FIELDS']

F = TypeVar('F', bound=Callable[..., Any])

CONTROLLERS_FAST = ('smc', 'kanayama')
# the numeric ControllerParams fields, in the row order of the kernel's parameter table
PARAM_FIELDS = ('k1', 'k2', 'l1', 'l2', 'alpha', 'beta', 'gamma', 'p', 'alpha_power',
                'lambda1', 'lambda2', 'lookahead_time', 'lookahead_filter', 'arrival_radius',
                'det_min', 'kx', 'ky', 'kth', 'kv', 'kw', 'rest_radius', 'rest_k_rho',
                'rest_k_alpha', 'rest_k_phi', 'rest_kv', 'rest_kw', 'rest_boundary',
                'rest_switch', 'hold_k_x', 'hold_k_theta', 'hold_radius', 'hold_heading', 'dt')
_NON_NUMERIC = ('controller', 'law', 'limits', 'robot')
_RUNSPEC_FIELDS = ('params', 'initial_pose', 'initial_velocity', 'disturbance', 'delay_steps')
_LIMIT_FIELDS = ('v_max', 'w_max', 'vdot_max', 'wdot_max', 'tau_max')
_ROBOT_FIELDS = ('mass', 'inertia', 'wheel_radius', 'half_axle')
_DIST_FIELDS = ('enabled', 'variance', 'period', 'clip', 'seed', 'distribution', 'bound')

(_K1, _K2, _L1, _L2, _ALPHA, _BETA, _GAMMA, _P, _ALPHA_POWER, _LAMBDA1, _LAMBDA2, _TL, _TF,
 _R_ARR, _DET_MIN, _KX, _KY, _KTH, _KV, _KW, _REST_RADIUS, _REST_K_RHO, _REST_K_ALPHA,
 _REST_K_PHI, _REST_KV, _REST_KW, _REST_BOUNDARY, _REST_SWITCH, _HOLD_K_X, _HOLD_K_THETA,
 _HOLD_RADIUS, _HOLD_HEADING, _DT) = range(len(PARAM_FIELDS))

_PI = math.pi
_TWO_PI = 2.0 * math.pi
_ROTATE_MIN_BATCH = 512   # model.step: the rotation path from this batch size on


def available() -> bool:
    """Whether numba imports (the ``fast`` extra is installed)."""
    return numba is not None


def _jit(f: F) -> F:
    """Compile ``f`` with numba (IEEE division: inf/nan, as numpy) when numba is there."""
    if numba is None:  # pragma: no cover
        return f
    return cast(F, numba.njit(cache=True, error_model='numpy')(f))


# ------------------------------------------------ numpy's elementwise semantics on floats

@_jit
def _max(a: float, b: float) -> float:
    """np.maximum: nan if either is nan."""
    if a != a or b != b:
        return a + b
    return a if a >= b else b


@_jit
def _min(a: float, b: float) -> float:
    """np.minimum: nan if either is nan."""
    if a != a or b != b:
        return a + b
    return a if a <= b else b


@_jit
def _clip(x: float, lo: float, hi: float) -> float:
    """np.clip: minimum(maximum(x, lo), hi), nan propagated."""
    return _min(_max(x, lo), hi)


@_jit
def _sign(x: float) -> float:
    """np.sign on a float (nan for nan)."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    if x == 0.0:
        return 0.0
    return x


@_jit
def _wrap(a: float) -> float:
    """ops.wrap_angle: wrap to [-pi, pi)."""
    return float(a - _TWO_PI * np.floor((a + _PI) / _TWO_PI))


@_jit
def _travel_direction(vr: float, ar: float, prev: int) -> int:
    """+1 / -1 from the sign of v_r; at a cusp from a_r; else the previous direction."""
    if vr > REST_EPS:
        return 1
    if vr < -REST_EPS:
        return -1
    if ar > REST_EPS:
        return 1
    if ar < -REST_EPS:
        return -1
    return prev


@_jit
def _park_v(a: float, f: float, rho: float, h: float) -> float:
    """Lyapunov function V = rho^2 / 2 + (alpha^2 + h phi^2) / 2 of the parking law."""
    return 0.5 * rho * rho + 0.5 * (a * a + h * f * f)


@_jit
def _reaching(s: float, k: float, robust: float, law: int, mixed: bool, alpha: float,
              beta: float, gamma: float, p: float, alpha_power: float) -> tuple[float, float]:
    """Reaching law plus robust term D = -(k R(s) + l) sgn(s); (18), (20), (21) corrected."""
    a = np.abs(s)
    if law == 0:
        r = 1.0 if mixed else a * 0.0 + 1.0   # a mixed-law batch takes where(law == 0, 1.0, ..)
    elif law == 1:
        r = a ** alpha_power                  # (20)
    else:                                     # (21): |s|^alpha / (P + (1 - P) e^(-beta |s|^gamma))
        r = a ** alpha / (p + (1.0 - p) * np.exp(-beta * a ** gamma))
    return -(k * r + robust) * _sign(s), r


@_jit
def _boundary(prm: Any, i: int) -> tuple[float, float]:
    """Boundary layers (B1 [m/s], B2 [rad/s]) of the parking and hold robust terms."""
    if prm[_REST_BOUNDARY, i] <= 0.0:
        return (_max(4.0 * prm[_L1, i] * prm[_DT, i], 1e-12),
                _max(4.0 * prm[_L2, i] * prm[_DT, i], 1e-12))
    return prm[_REST_BOUNDARY, i], prm[_REST_BOUNDARY, i]


@_jit
def _control(ctrl: int, mixed: bool, law: int, prm: Any, i: int, lim: Any, rob: Any,
             xc: float, yc: float, thc: float, v: float, w: float,
             rx: float, ry: float, rth: float, rv: float, rw: float, ra: float, ral: float,
             cr: float, sr: float, c: float, s: float, d: float, mode_prev: int,
             dir_prev: int) -> Any:
    """
    One control step of one run: ``controllers.control`` for ``smc`` and ``kanayama``.

    ``c``, ``s`` are cos/sin of the measured heading ``thc``, ``cr``, ``sr``
    of theta_r. Returns the 20 :class:`~smc_tracker.core.controllers.Command` values in
    field order, all floats (saturation, mode and direction are whole numbers).
    """
    # posture error (3) with cos/sin of theta_e (model.posture_error_cs)
    dx, dy = rx - xc, ry - yc
    xe = c * dx + s * dy
    ye = -s * dx + c * dy
    the = _wrap(rth - thc)
    ce = cr * c + sr * s
    se = sr * c - cr * s
    # mode and working frame (controllers._select_mode, docs/design.md section 4)
    rest = (np.abs(rv) <= REST_EPS) & (np.abs(rw) <= REST_EPS) \
        & (np.abs(ra) <= REST_EPS) & (np.abs(ral) <= REST_EPS)
    track_dir = _travel_direction(rv, ra, dir_prev)
    rho = 0.0
    a_f = 0.0
    f_f = 0.0
    if not rest:
        mode = 0
        dirn = track_dir
    else:
        ex, ey = rx - xc, ry - yc                      # controllers._park_angles
        rho = np.sqrt(ex * ex + ey * ey)
        psi = np.arctan2(ey, ex)
        a_f = _wrap(psi - thc)
        f_f = _wrap(rth - psi)
        h = prm[_REST_K_PHI, i]
        the_abs = np.abs(the)
        was_track = mode_prev == 0
        enter_park = was_track & (rho <= prm[_REST_RADIUS, i])
        hr, hh = prm[_HOLD_RADIUS, i], prm[_HOLD_HEADING, i]
        in_band = (rho <= hr) & (the_abs <= hh)
        keep_band = (rho <= 2.0 * hr) & (the_abs <= 2.0 * hh)
        resting = (not was_track) | enter_park
        held = resting & (in_band | ((mode_prev == 2) & keep_band))
        if resting:
            mode = 2 if held else 1
        else:
            mode = 0
        v_f = _park_v(a_f, f_f, rho, h)
        v_b = _park_v(_wrap(a_f - _PI), _wrap(f_f + _PI), rho, h)
        best = -1 if v_b < v_f else 1
        cur_v = v_b if dir_prev < 0 else v_f
        oth_v = v_f if dir_prev < 0 else v_b
        kept = -dir_prev if oth_v < cur_v - prm[_REST_SWITCH, i] else dir_prev
        park_dir = best if (was_track | (mode_prev == 2)) else kept
        if mode == 0:
            dirn = track_dir
        elif mode == 1:
            dirn = park_dir
        else:
            dirn = dir_prev
    # the tracking law in the working frame (controllers._mirror, controllers._track)
    v_w = dirn * v
    vr_w, ar_w = dirn * rv, dirn * ra
    xe_w, ye_w = dirn * xe, dirn * ye
    if ctrl == 1:  # kanayama: v_c = v_r cos th_e + kx x_e, w_c = w_r + v_r (ky y_e + kth sin th_e)
        vc = vr_w * ce + prm[_KX, i] * xe_w
        wc = rw + vr_w * (prm[_KY, i] * ye_w + prm[_KTH, i] * se)
        s1, s2 = vc - v_w, wc - w
        zero = 0.0 * s1
        vdot_w = ar_w + prm[_KV, i] * s1
        wdot_c = ral + prm[_KW, i] * s2
        tca, r1, r2, det, d_d, sat0 = the, zero, zero, zero + 1.0, zero, 0
    else:  # smc: approach-angle surface (16) (controllers._surfaces_approach)
        xe_d = ye_w * w - v_w + vr_w * ce    # (4)
        ye_d = -xe_w * w + vr_w * se
        the_d = rw - w
        tl, tf = prm[_TL, i], prm[_TF, i]
        d_d = (tl * np.abs(vr_w) - d) / tf
        d_dd = (tl * _sign(vr_w) * ar_w - d_d) / tf
        xp = xe_w + d * ce
        yp = ye_w + d * se
        xp_d = xe_d + d_d * ce - d * se * the_d
        yp_d = ye_d + d_d * se + d * ce * the_d
        rho2 = xp * xp + yp * yp
        xe_dd0 = ye_d * w + ar_w * ce - vr_w * se * the_d
        ye_dd0 = -xe_d * w + ar_w * se + vr_w * ce * the_d
        xp_dd0 = (xe_dd0 + d_dd * ce - 2.0 * d_d * se * the_d - d * ce * the_d * the_d
                  - d * se * ral)
        yp_dd0 = (ye_dd0 + d_dd * se + 2.0 * d_d * ce * the_d - d * se * the_d * the_d
                  + d * ce * ral)
        big_n = xp * yp_d - yp * xp_d
        n_d0 = xp * yp_dd0 - yp * xp_dd0
        lam1, lam2 = prm[_LAMBDA1, i], prm[_LAMBDA2, i]
        r_arr = prm[_R_ARR, i]
        if rho2 <= r_arr * r_arr:  # arrival: theta_a := theta_r (13), row 2 becomes (0, -1)
            tca = the
            tca_d = the_d
            c2 = ral + lam2 * the_d
            a21 = 0.0
        else:
            tca = np.arctan2(yp, xp)
            tca_d = big_n / rho2
            c2 = (n_d0 / rho2 - 2.0 * big_n * (xp * xp_d + yp * yp_d) / (rho2 * rho2)
                  + lam2 * tca_d)
            a21 = yp / rho2
        s1 = xe_d + lam1 * xe_w
        s2 = tca_d + lam2 * tca
        c1 = xe_dd0 + lam1 * xe_d
        a22 = -1.0 + 0.0 * a21
        al, be, ga, pp, ap = (prm[_ALPHA, i], prm[_BETA, i], prm[_GAMMA, i], prm[_P, i],
                              prm[_ALPHA_POWER, i])
        dd1, r1 = _reaching(s1, prm[_K1, i], prm[_L1, i], law, mixed, al, be, ga, pp, ap)
        dd2, r2 = _reaching(s2, prm[_K2, i], prm[_L2, i], law, mixed, al, be, ga, pp, ap)
        b1, b2 = dd1 - c1, dd2 - c2
        # the exact 2x2 solve of the law (28), determinant floored at det_min
        det = -a22 - ye_w * a21
        det_min = prm[_DET_MIN, i]
        small = np.abs(det) < det_min
        if small:
            det_f = -det_min if det < 0.0 else det_min
        else:
            det_f = det
        vdot_w = (a22 * b1 - ye_w * b2) / det_f
        wdot_c = (-a21 * b1 - b2) / det_f
        sat0 = SAT_DET if small else 0
    vdot_c = dirn * vdot_w
    if mode == 1:  # parking law (controllers._park), frame = dirn
        if dirn < 0:
            a = _wrap(a_f - _PI)
            f = _wrap(f_f + _PI)
        else:
            a = a_f
            f = f_f
        vp = dirn * v
        g_rho, g_a, h = prm[_REST_K_RHO, i], prm[_REST_K_ALPHA, i], prm[_REST_K_PHI, i]
        ca, sa = np.cos(a), np.sin(a)
        if np.abs(a) < 1e-4:  # controllers._sinc_terms
            sinc = 1.0 - a * a / 6.0
            dsinc = -a / 3.0
        else:
            sinc = np.sin(a) / a
            dsinc = (a * np.cos(a) - np.sin(a)) / (a * a)
        g = ca * sinc
        dg = -sa * sinc + ca * dsinc
        v_c = g_rho * rho * ca
        w_c = g_a * a + g_rho * g * (a - h * f)
        hr = prm[_HOLD_RADIUS, i]
        rho_s = np.sqrt(rho * rho + hr * hr)
        psi_d = vp * sa / rho_s
        a_d = psi_d - w
        f_d = -psi_d
        v_c_d = g_rho * (-vp + rho * w * sa)
        w_c_d = g_a * a_d + g_rho * (dg * a_d * (a - h * f) + g * (a_d - h * f_d))
        s_v, s_w = v_c - vp, w_c - w
        bb1, bb2 = _boundary(prm, i)
        vdot_pw = v_c_d + prm[_REST_KV, i] * s_v + prm[_L1, i] * _clip(s_v / bb1, -1.0, 1.0)
        wdot_c = w_c_d + prm[_REST_KW, i] * s_w + prm[_L2, i] * _clip(s_w / bb2, -1.0, 1.0)
        vdot_c = dirn * vdot_pw
        s1, s2, tca = s_v, s_w, a
        r1, r2, det, sat0 = 0.0, 0.0, 1.0, 0
    elif mode == 2:  # hold law (controllers._hold), real frame
        hkx, hkt = prm[_HOLD_K_X, i], prm[_HOLD_K_THETA, i]
        v_c = hkx * xe
        w_c = hkt * the
        v_c_d = hkx * (ye * w - v)
        w_c_d = -hkt * w
        s_v, s_w = v_c - v, w_c - w
        bb1, bb2 = _boundary(prm, i)
        vdot_c = v_c_d + prm[_REST_KV, i] * s_v + prm[_L1, i] * _clip(s_v / bb1, -1.0, 1.0)
        wdot_c = w_c_d + prm[_REST_KW, i] * s_w + prm[_L2, i] * _clip(s_w / bb2, -1.0, 1.0)
        s1, s2, tca = s_v, s_w, the
        r1, r2, det, sat0 = 0.0, 0.0, 1.0, 0
    # limits (controllers.apply_limits) and the computed torque (9)
    vdot, wdot = vdot_c, wdot_c
    sat = 0
    if lim[2] > 0.0:
        if np.abs(vdot) > lim[2]:
            sat += SAT_VDOT
        vdot = _clip(vdot, -lim[2], lim[2])
    if lim[3] > 0.0:
        if np.abs(wdot) > lim[3]:
            sat += SAT_WDOT
        wdot = _clip(wdot, -lim[3], lim[3])
    dtp = prm[_DT, i]
    if lim[0] > 0.0:
        lo, hi = (-lim[0] - v) / dtp, (lim[0] - v) / dtp
        if (vdot < lo) | (vdot > hi):
            sat += SAT_V
        vdot = _clip(vdot, _min(lo, 0.0), _max(hi, 0.0))
    if lim[1] > 0.0:
        lo, hi = (-lim[1] - w) / dtp, (lim[1] - w) / dtp
        if (wdot < lo) | (wdot > hi):
            sat += SAT_W
        wdot = _clip(wdot, _min(lo, 0.0), _max(hi, 0.0))
    ha = rob[0] * rob[2] / 2.0                 # H of (7): m r / 2, I r / (2 b)
    hc = rob[1] * rob[2] / (2.0 * rob[3])
    tau_r, tau_l = ha * vdot + hc * wdot, ha * vdot - hc * wdot
    if lim[4] > 0.0:
        tm = lim[4]
        over = _max(np.abs(tau_r), np.abs(tau_l))
        if over > tm:
            sat += SAT_TAU
            scale = tm / over
        else:
            scale = 1.0
        tau_r, tau_l = tau_r * scale, tau_l * scale
        vdot = (tau_r + tau_l) / (rob[0] * rob[2])
        wdot = rob[3] * (tau_r - tau_l) / (rob[1] * rob[2])
    flip = _PI if dirn < 0 else 0.0
    theta_a = _wrap(tca + thc + flip)
    return (vdot, wdot, tau_r, tau_l, vdot - ra, wdot - ral, xe, ye, the, theta_a, tca,
            s1, s2, r1, r2, det, d_d, float(sat + sat0), float(mode), float(dirn))


@_jit
def _rotate(c: float, s: float, d: float) -> tuple[float, float]:
    """model._rotate: cos/sin of (theta + d) from cos/sin(theta), |d| < 0.05 rad."""
    d2 = d * d
    sd = d * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0)))
    cd = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0 * (1.0 - d2 / 56.0)))
    return c * cd - s * sd, s * cd + c * sd


@_jit
def _yaw_roundtrip(yaw: float) -> float:
    """model.yaw_roundtrip: yaw -> quaternion (0, 0, qz, qw) -> yaw (tf2 getYaw)."""
    qz, qw = np.sin(0.5 * yaw), np.cos(0.5 * yaw)
    return float(np.arctan2(2.0 * (qw * qz + 0.0 * 0.0), 1.0 - 2.0 * (0.0 * 0.0 + qz * qz)))


@_jit
def _run_group(ctrl: int, mixed: bool, law: Any, prm: Any, lim: Any, rob: Any, dt: float,
               refs: Any, crs: Any, init: Any, mem_d: Any, mem_dir: Any, dist: Any,
               delay: Any, yaw_q: bool, record: bool, sig_pos: Any, st: Any, rec: Any,
               div_t: Any) -> None:
    """
    Run the step loop of ``simulate._simulate_group`` over one batch.

    refs (K+1, 8, nr) and crs (K+1, 2, nr) cos/sin of theta_r, nr = 1 (shared)
    or n; init (5, n); dist (K, 2, n); st (K+1, 5, n) or (1, 5, n); rec
    (signals, K, n), sig_pos[j] the row of Command field j (-1: not kept).
    """
    n = init.shape[1]
    k_steps = dist.shape[0]
    shared = refs.shape[2] == 1
    x = init.copy()
    d = mem_d.copy()
    mode = np.zeros(n, dtype=np.int64)
    dirn = mem_dir.copy()
    acc_v = np.empty(n)
    acc_w = np.empty(n)
    cth = np.empty(n)   # cos/sin of the heading at t_k: the law's and RK4's first stage
    sth = np.empty(n)
    d_max = 0
    for i in range(n):
        d_max = max(d_max, delay[i])
    slots = d_max + 1
    buf_v = np.zeros((slots, n))
    buf_w = np.zeros((slots, n))
    if record:
        for j in range(5):
            for i in range(n):
                st[0, j, i] = init[j, i]
    h2 = 0.5 * dt
    kk = dt / 6.0
    for k in range(k_steps):
        # pass 1: every run's command and acceleration
        for i in range(n):
            jr = 0 if shared else i
            cth[i], sth[i] = np.cos(x[2, i]), np.sin(x[2, i])
            if yaw_q:
                thm = _yaw_roundtrip(x[2, i])
                cm, sm = np.cos(thm), np.sin(thm)
            else:
                thm, cm, sm = x[2, i], cth[i], sth[i]
            out = _control(ctrl, mixed, law[i], prm, i, lim, rob, x[0, i], x[1, i], thm,
                           x[3, i], x[4, i], refs[k, 1, jr], refs[k, 2, jr], refs[k, 3, jr],
                           refs[k, 4, jr], refs[k, 5, jr], refs[k, 6, jr], refs[k, 7, jr],
                           crs[k, 0, jr], crs[k, 1, jr], cm, sm, d[i], mode[i], dirn[i])
            tau_r, tau_l = out[2], out[3]
            vdot = (tau_r + tau_l) / (rob[0] * rob[2])         # accel_from_torque, (7)
            wdot = rob[3] * (tau_r - tau_l) / (rob[1] * rob[2])
            if d_max > 0:  # actuation delay: the command of step k - delay (zero before)
                buf_v[k % slots, i] = vdot
                buf_w[k % slots, i] = wdot
                back = (k - delay[i]) % slots
                vdot, wdot = buf_v[back, i], buf_w[back, i]
            acc_v[i] = vdot - dist[k, 0, i]                    # (8): minus the disturbance
            acc_w[i] = wdot - dist[k, 1, i]
            d[i] = d[i] + dt * out[16]
            mode[i] = int(out[18])
            dirn[i] = int(out[19])
            if record:
                rec_out(rec, sig_pos, k, i, out)
        # pass 2: RK4 with the accelerations held (model.step); the rotation path is a
        # batch-wide choice, as in numpy
        rotate = n >= _ROTATE_MIN_BATCH
        if rotate:
            for i in range(n):
                w = x[4, i]
                w2 = w + acc_w[i] * h2
                if not ((np.abs(h2 * w) < 0.05) & (np.abs(h2 * w2) < 0.05)
                        & (np.abs(dt * w2) < 0.05)):
                    rotate = False
                    break
        for i in range(n):
            px, py, th, v, w = x[0, i], x[1, i], x[2, i], x[3, i], x[4, i]
            a, al = acc_v[i], acc_w[i]
            v2, w2 = v + a * h2, w + al * h2
            v4, w4 = v + a * dt, w + al * dt
            dd2, dd3, dd4 = h2 * w, h2 * w2, dt * w2
            c1, s1 = cth[i], sth[i]
            if rotate:
                c2, s2 = _rotate(c1, s1, dd2)
                c3, s3 = _rotate(c1, s1, dd3)
                c4, s4 = _rotate(c1, s1, dd4)
            else:
                c2, s2 = np.cos(th + dd2), np.sin(th + dd2)
                c3, s3 = np.cos(th + dd3), np.sin(th + dd3)
                c4, s4 = np.cos(th + dd4), np.sin(th + dd4)
            nx = px + kk * (v * c1 + 2.0 * v2 * (c2 + c3) + v4 * c4)
            ny = py + kk * (v * s1 + 2.0 * v2 * (s2 + s3) + v4 * s4)
            nth = th + kk * (w + 4.0 * w2 + w4)
            if record:
                st[k + 1, 0, i] = nx
                st[k + 1, 1, i] = ny
                st[k + 1, 2, i] = nth
                st[k + 1, 3, i] = v4
                st[k + 1, 4, i] = w4
            # a non-finite acceleration makes the new state non-finite: one test of the sum
            if not np.isfinite(nx + ny + nth + v4 + w4):
                if div_t[i] != div_t[i]:
                    div_t[i] = k * dt
                nx = ny = nth = v4 = w4 = np.nan
                d[i] = np.nan
            x[0, i], x[1, i], x[2, i], x[3, i], x[4, i] = nx, ny, nth, v4, w4
    if not record:
        for j in range(5):
            for i in range(n):
                st[0, j, i] = x[j, i]


@_jit
def rec_out(rec: Any, sig_pos: Any, k: int, i: int, out: Any) -> None:
    """Write the kept Command fields of run ``i`` at step ``k``."""
    for j in range(20):
        pj = sig_pos[j]
        if pj >= 0:
            rec[pj, k, i] = out[j]


def _refuse_unknown(runs: Sequence[RunSpec]) -> None:
    """Raise a ValueError naming what the kernel does not cover (controllers, new fields)."""
    checks = (
        ('RunSpec', RunSpec, _RUNSPEC_FIELDS),
        ('ControllerParams', ControllerParams, PARAM_FIELDS + _NON_NUMERIC),
        ('LimitParams', LimitParams, _LIMIT_FIELDS),
        ('RobotParams', RobotParams, _ROBOT_FIELDS),
        ('DisturbanceParams', DisturbanceParams, _DIST_FIELDS),
    )
    for what, cls, known in checks:
        new = [f.name for f in fields(cls) if f.name not in known]
        if new:
            msg = (f'simulate_fast does not cover {what} field(s) {", ".join(new)}: '
                   f'use simulate (numpy backend)')
            raise ValueError(msg)
    for i, r in enumerate(runs):
        c = r.params.controller
        if c not in CONTROLLERS_FAST:
            msg = (f'simulate_fast does not cover controller {c!r} (runs[{i}]); it covers '
                   f'{", ".join(CONTROLLERS_FAST)}: use simulate (numpy backend)')
            raise ValueError(msg)


def simulate_fast(trajectory: Trajectory, runs: Sequence[RunSpec], duration: float,
                  dt: float | None = None, yaw_through_quaternion: bool = False,
                  record: bool = True, signals: Sequence[str] | None = None) -> SimResult:
    """
    Simulate like :func:`~smc_tracker.core.simulate.simulate` (numpy), with the compiled kernel.

    Same arguments (no ``backend``) and the same :class:`SimResult`; runs
    the kernel covers (module text) only, the rest refused with a
    ValueError naming it. RuntimeError without numba.
    """
    if numba is None:
        msg = "simulate_fast needs numba: pip install 'smc_tracker[fast]' (or numba)"
        raise RuntimeError(msg)
    if not (math.isfinite(duration) and duration > 0.0):
        msg = f'duration must be > 0 [s], got {duration!r}'
        raise ValueError(msg)
    runs = list(runs)
    dt = control_period(runs, dt)
    names = checked_signals(signals)
    _refuse_unknown(runs)
    n = len(runs)
    k_steps, t, refs, dist = shared_tables(trajectory, runs, duration, dt,
                                           yaw_through_quaternion)
    by: dict[tuple[Any, ...], list[int]] = {}
    for i, r in enumerate(runs):
        by.setdefault((r.params.controller, r.params.limits, r.params.robot), []).append(i)
    if refs.ndim == 3 and (refs.shape[2] != n or len(by) > 1):
        msg = (f'a reference of arrays (one column per run) needs one column per run and one '
               f'batch (controller, limits, robot); got {refs.shape[2]} columns for {n} runs '
               f'in {len(by)} batches')
        raise ValueError(msg)
    r3 = refs if refs.ndim == 3 else refs[:, :, None]
    kk = k_steps + 1 if record else 1
    state = np.empty((n, kk, 5))
    sig = {name: np.empty((n, k_steps if record else 0)) for name in names}
    diverged = np.full(n, np.nan)
    sig_pos = np.full(len(SIGNALS), -1, dtype=np.int64)
    for jj, nm in enumerate(names):
        sig_pos[SIGNALS.index(nm)] = jj
    for idx in by.values():
        ia = np.asarray(idx)
        ref_g = np.ascontiguousarray(r3 if r3.shape[2] == 1 else r3[:, :, ia])
        st_g, rec_g, div_g = _group(runs, ia, ref_g, dist, dt, yaw_through_quaternion,
                                    record, sig_pos, len(names))
        diverged[ia] = div_g
        state[ia] = np.transpose(st_g, (2, 0, 1))
        if record:
            for jj, name in enumerate(names):
                sig[name][ia, :] = rec_g[jj].T
    return SimResult(t, state, refs, sig, dist, diverged, runs)


def _group(runs: Sequence[RunSpec], ia: np.ndarray, ref_g: np.ndarray, dist: np.ndarray,
           dt: float, yaw_q: bool, record: bool, sig_pos: np.ndarray,
           n_sig: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run the kernel over one batch (same controller, limits, robot); (st, rec, div)."""
    group = [runs[int(i)] for i in ia]
    ng = len(group)
    p0 = group[0].params
    prm = np.array([[float(getattr(r.params, f)) for r in group] for f in PARAM_FIELDS])
    laws = {r.params.law for r in group}
    law = np.array([LAWS.index(r.params.law) for r in group], dtype=np.int64)
    lim = np.array([float(getattr(p0.limits, f)) for f in _LIMIT_FIELDS])
    rob = np.array([float(getattr(p0.robot, f)) for f in _ROBOT_FIELDS])
    init = np.array([[*r.initial_pose, *r.initial_velocity] for r in group], dtype=float).T
    init = np.ascontiguousarray(init)
    crs = np.ascontiguousarray(np.stack([np.cos(ref_g[:, 3, :]), np.sin(ref_g[:, 3, :])],
                                        axis=1))
    # initial memory (controllers.initial_memory): d = tau_L |v_r| (smc), tracking
    v0, a0 = ref_g[0, 4, :], ref_g[0, 6, :]
    if p0.controller == 'smc':
        d0 = prm[PARAM_FIELDS.index('lookahead_time')] * np.abs(v0)
    else:
        d0 = v0 * 0.0
    mem_d = np.broadcast_to(d0, (ng,)).copy()
    dir0 = np.where(v0 > REST_EPS, 1, np.where(v0 < -REST_EPS, -1, np.where(
        a0 > REST_EPS, 1, np.where(a0 < -REST_EPS, -1, 1))))
    mem_dir = np.ascontiguousarray(dir0 * np.ones(ng, dtype=np.int64), dtype=np.int64)
    dist_g = np.ascontiguousarray(np.transpose(dist[ia], (1, 2, 0)))   # (K, 2, n)
    delay = np.array([int(r.delay_steps) for r in group], dtype=np.int64)
    k_steps = dist.shape[1]
    st = np.empty((k_steps + 1 if record else 1, 5, ng))
    rec = np.empty((n_sig if record else 0, k_steps, ng))
    div_t = np.full(ng, np.nan)
    ctrl = CONTROLLERS_FAST.index(p0.controller)
    _run_group(ctrl, len(laws) > 1, law, prm, lim, rob, float(dt), ref_g, crs, init, mem_d,
               mem_dir, dist_g, delay, bool(yaw_q), bool(record), sig_pos, st, rec, div_t)
    return st, rec, div_t
