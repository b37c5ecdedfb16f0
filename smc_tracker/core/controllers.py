"""
Tracking controllers: the approach-angle SMC of the paper and two baselines.

Every controller is a pure function ``control(robot, ref, memory, params,
ops)`` of the measured robot state ``(x, y, theta, v, w)``, the reference
(:class:`~smc_tracker.core.references.Reference`), a small controller memory
(the aim-point offset) and its frozen :class:`ControllerParams`. It returns a
:class:`Command`: the commanded accelerations (vdot, wdot) = zdot_r + u, the
computed torque (9) and the internal signals. ``ops`` selects float (nodes)
or numpy (batched simulation) arithmetic; the code is the same.

Controllers (``ControllerParams.controller``):

``smc``
    The paper's approach-angle SMC, regularised (see ``docs/design.md``):
    the approach angle aims at a point ``d`` ahead of the reference along its
    heading, ``d`` following ``lookahead_time * |v_r|`` through a first-order
    filter (so velocity steps do not jump the surface); inside
    ``arrival_radius`` of the aim point theta_a becomes theta_r (eq. 13's
    second branch, widened from a point to a disc); the determinant of the
    2x2 acceleration system is floored at ``det_min`` (sign kept).
``smc-paper``
    The paper's law as written: d = 0, theta_a = theta_r only when the robot
    is exactly on the reference, no determinant floor. It produces inf/nan
    where the paper's law does; simulations stop there and say so.
``smc-atan``
    The earlier SMC whose angular surface is built on (12):
    sigma_2 = theta_e + atan(v_r y_e), s2 = sigma_2_dot + sigma_2. It cannot
    converge y_e when v_r = 0.
``kanayama``
    Kanayama et al. (1990) kinematic tracker with a velocity loop:
    v_c = v_r cos th_e + kx x_e, w_c = w_r + v_r (ky y_e + kth sin th_e),
    vdot = dv_r/dt + kv (v_c - v), wdot = dw_r/dt + kw (w_c - w).
    Its "surfaces" s1, s2 are the velocity errors (v_c - v, w_c - w).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
import math
from typing import Any, NamedTuple

from smc_tracker.core.model import (accel_from_torque, posture_error_cs, RobotParams,
                                    torque_from_accel)
from smc_tracker.core.ops import SCALAR, wrap_angle

__all__ = [
    'CONTROLLERS', 'LAWS', 'ControllerParams', 'LimitParams', 'Command',
    'control', 'reaching_law', 'initial_memory', 'advance_memory', 'apply_limits',
    'approach_options',
    'SAT_V', 'SAT_W', 'SAT_VDOT', 'SAT_WDOT', 'SAT_TAU', 'SAT_DET',
]

CONTROLLERS = ('smc', 'smc-paper', 'smc-atan', 'kanayama')
LAWS = ('sign', 'power', 'proposed')

# saturation bits reported in Command.saturation
SAT_V, SAT_W, SAT_VDOT, SAT_WDOT, SAT_TAU, SAT_DET = 1, 2, 4, 8, 16, 32


@dataclass(frozen=True)
class LimitParams:
    """
    Actuator limits applied after the law; 0 disables a limit.

    The defaults fit the default robot (``RobotParams``) and the paper's
    Condition 2, whose reference runs at 5 m/s.
    """

    v_max: float = 6.0        # [m/s]
    w_max: float = 10.0       # [rad/s]
    vdot_max: float = 20.0    # [m/s^2]
    wdot_max: float = 60.0    # [rad/s^2]
    tau_max: float = 10.0     # [N m] per wheel

    def __post_init__(self) -> None:
        for f in fields(self):
            val = getattr(self, f.name)
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val >= 0.0):
                msg = f'limits.{f.name} must be a finite number >= 0 (0 disables), got {val!r}'
                raise ValueError(msg)

    @classmethod
    def off(cls) -> LimitParams:
        """No limits at all."""
        return cls(0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ControllerParams:
    """Gains and options of a controller (section 4 values by default)."""

    controller: str = 'smc'
    law: str = 'proposed'
    k1: float = 5.0               # [1/s^2] reaching gain of s1 (K of (18), (20), (21))
    k2: float = 5.0               # [1/s^2] reaching gain of s2
    l1: float = 0.6               # [m/s^2] robust gain, > disturbance bound f_m1
    l2: float = 0.6               # [rad/s^2] robust gain, > f_m2
    alpha: float = 0.3            # exponent of |S| in R(S) of law (21)
    beta: float = 0.3             # rate of the exponential in R(S) of (21)
    gamma: float = 0.2            # exponent of |S| inside the exponential of (21)
    p: float = 0.3                # offset P of (21), 0 < P < 1
    alpha_power: float = 1.5      # exponent of the power-rate law (20)
    lambda1: float = 2.0          # [1/s] s1 = xe_dot + lambda1 xe ((15) has 1; see docs/design.md)
    lambda2: float = 2.0          # [1/s] s2 = theta_ca_dot + lambda2 theta_ca ((15) has 1)
    lookahead_time: float = 0.2   # [s] tau_L: aim point d = tau_L |v_r| ahead (smc)
    lookahead_filter: float = 0.3  # [s] time constant of the filter on d (> 0)
    arrival_radius: float = 0.005  # [m] theta_a := theta_r within this distance (smc)
    det_min: float = 0.05         # floor on |det| of the 2x2 acceleration system (smc)
    kx: float = 3.0               # [1/s] Kanayama
    ky: float = 9.0               # [1/m^2] Kanayama
    kth: float = 6.0              # [1/m] Kanayama
    kv: float = 20.0              # [1/s] velocity loop of kanayama
    kw: float = 20.0              # [1/s] velocity loop of kanayama
    dt: float = 0.001             # [s] control period (for velocity limits)
    limits: LimitParams = LimitParams()
    robot: RobotParams = RobotParams()

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            msg = f'controller must be one of {", ".join(CONTROLLERS)}; got {self.controller!r}'
            raise ValueError(msg)
        if self.law not in LAWS:
            msg = f'law must be one of {", ".join(LAWS)}; got {self.law!r}'
            raise ValueError(msg)
        for f in fields(self):
            if f.name in ('controller', 'law', 'limits', 'robot'):
                continue
            val = getattr(self, f.name)
            if isinstance(val, bool) or not isinstance(val, (int, float)) \
                    or not math.isfinite(val):
                msg = f'{f.name} must be a finite number, got {val!r}'
                raise ValueError(msg)
            lo, hi, lo_open, hi_open = PARAM_RANGES[f.name]
            if val < lo or val > hi or (lo_open and val == lo) or (hi_open and val == hi):
                lb = '(' if lo_open else '['
                rb = ')' if hi_open else ']'
                msg = f'{f.name} must be in {lb}{lo}, {hi}{rb}, got {val!r}'
                raise ValueError(msg)

    def with_(self, **kw: Any) -> ControllerParams:
        """Copy with some fields replaced (validated again)."""
        return replace(self, **kw)


INF = math.inf
# name: (low, high, low open, high open)
PARAM_RANGES: dict[str, tuple[float, float, bool, bool]] = {
    'k1': (0.0, 1e6, True, False), 'k2': (0.0, 1e6, True, False),
    'l1': (0.0, 1e6, False, False), 'l2': (0.0, 1e6, False, False),
    'alpha': (0.0, 10.0, True, False), 'beta': (0.0, 100.0, True, False),
    'gamma': (0.0, 10.0, True, False), 'p': (0.0, 1.0, True, True),
    'alpha_power': (0.0, 10.0, True, False),
    'lambda1': (0.0, 100.0, True, False), 'lambda2': (0.0, 100.0, True, False),
    'lookahead_time': (0.0, 10.0, False, False), 'lookahead_filter': (0.0, 10.0, True, False),
    'arrival_radius': (0.0, 10.0, False, False), 'det_min': (0.0, 1.0, False, False),
    'kx': (0.0, 1e4, False, False), 'ky': (0.0, 1e4, False, False),
    'kth': (0.0, 1e4, False, False), 'kv': (0.0, 1e4, True, False),
    'kw': (0.0, 1e4, True, False), 'dt': (1e-6, 1.0, False, False),
}


class Command(NamedTuple):
    """Output of one control step (frozen). Floats, or arrays in a batch."""

    vdot: Any          # [m/s^2] commanded linear acceleration (after limits)
    wdot: Any          # [rad/s^2] commanded angular acceleration (after limits)
    tau_r: Any         # [N m] right wheel torque, (9)
    tau_l: Any         # [N m] left wheel torque, (9)
    u1: Any            # [m/s^2] u = zdot_c - zdot_r (before the disturbance)
    u2: Any            # [rad/s^2]
    xe: Any            # [m] posture error (3)
    ye: Any            # [m]
    the: Any           # [rad]
    theta_a: Any       # [rad] approach angle (13)
    theta_ca: Any      # [rad] theta_a - theta_c
    s1: Any            # [m/s] sliding surface (16)
    s2: Any            # [rad/s]
    r1: Any            # reaching-law term R(s1) ((21); 1 for (18), |s|^a for (20))
    r2: Any
    det: Any           # determinant of the 2x2 acceleration system (unfloored)
    d_dot: Any         # [m/s] rate of the aim-point offset (memory update)
    saturation: Any    # bitmask of SAT_* flags (int or int array)


def reaching_law(ops: Any, s: Any, k: Any, robust: Any, prm: Any) -> tuple[Any, Any]:
    """
    Reaching law plus robust term: D = -(k R(s) + l) sgn(s); returns (D, R).

    (18) ``sign``:  R = 1.
    (20) ``power``: R = |s|^alpha_power.
    (21) ``proposed`` (corrected, PAPER-NOTES section 1):
         R = |s|^alpha / (P + (1 - P) exp(-beta |s|^gamma)).
    """
    a = ops.abs(s)
    law = prm.law
    if isinstance(law, str):
        if law == 'sign':
            r = a * 0.0 + 1.0
        elif law == 'power':
            r = ops.power(a, prm.alpha_power)
        else:
            r = _r_proposed(ops, a, prm)
    else:  # a batch mixing laws: law codes are indices into LAWS
        r = ops.where(law == 0, 1.0,
                      ops.where(law == 1, ops.power(a, prm.alpha_power), _r_proposed(ops, a, prm)))
    return -(k * r + robust) * ops.sign(s), r


def _r_proposed(ops: Any, a: Any, prm: Any) -> Any:
    """Return R(S) of (21), corrected: |s|^alpha / (P + (1 - P) exp(-beta |s|^gamma))."""
    return ops.div(ops.power(a, prm.alpha),
                   prm.p + (1.0 - prm.p) * ops.exp(-prm.beta * ops.power(a, prm.gamma)))


def approach_options(prm: Any) -> tuple[Any, Any, Any]:
    """
    Return (lookahead_time [s], arrival_radius [m], det_min) in force.

    ``smc-paper`` is the approach-angle law with all three regularisations
    off: aim at the reference itself, theta_a = theta_r only exactly on it
    (13), no floor on the determinant.
    """
    if prm.controller == 'smc-paper':
        return 0.0, 0.0, 0.0
    return prm.lookahead_time, prm.arrival_radius, prm.det_min


def initial_memory(ref: Any, prm: Any) -> Any:
    """Aim-point offset d [m] at the start: lookahead_time * |v_r|."""
    if prm.controller not in ('smc', 'smc-paper'):
        return ref.v * 0.0
    return approach_options(prm)[0] * abs(ref.v)


def advance_memory(d: Any, cmd: Command, dt: float) -> Any:
    """Aim-point offset after one control period (explicit Euler of the filter)."""
    return d + dt * cmd.d_dot


def _surfaces_approach(ops: Any, e: tuple[Any, ...], robot: tuple[Any, ...], ref: Any,
                       d: Any, prm: Any) -> tuple[Any, ...]:
    """
    Approach-angle surface (16) and its derivative split as sdot = A a + C.

    Returns (s1, s2, C1, C2, A21, A22, theta_ca, rho2). Row 1 of A is (-1, y_e).
    """
    xe, ye, the, ce, se = e
    v, w = robot[3], robot[4]
    vr, wr, ar, alr = ref.v, ref.w, ref.a, ref.alpha
    xe_d, ye_d, the_d = ye * w - v + vr * ce, -xe * w + vr * se, wr - w  # (4)
    # aim-point offset d and its derivatives (first-order filter on tau_L |v_r|);
    # with tau_L = 0 (smc-paper) d stays exactly 0: the paper's aim at the reference
    tl, r_arr, _ = approach_options(prm)
    d_d = (tl * ops.abs(vr) - d) / prm.lookahead_filter
    d_dd = (tl * ops.sign(vr) * ar - d_d) / prm.lookahead_filter
    xp = xe + d * ce
    yp = ye + d * se
    xp_d = xe_d + d_d * ce - d * se * the_d
    yp_d = ye_d + d_d * se + d * ce * the_d
    rho2 = xp * xp + yp * yp
    # control-free parts of the second derivatives (a = (vdot, wdot) = 0)
    xe_dd0 = ye_d * w + ar * ce - vr * se * the_d
    ye_dd0 = -xe_d * w + ar * se + vr * ce * the_d
    xp_dd0 = xe_dd0 + d_dd * ce - 2.0 * d_d * se * the_d - d * ce * the_d * the_d - d * se * alr
    yp_dd0 = ye_dd0 + d_dd * se + 2.0 * d_d * ce * the_d - d * se * the_d * the_d + d * ce * alr
    big_n = xp * yp_d - yp * xp_d
    n_d0 = xp * yp_dd0 - yp * xp_dd0
    tca = ops.atan2(yp, xp)
    tca_d = ops.div(big_n, rho2)
    c2 = (ops.div(n_d0, rho2) - ops.div(2.0 * big_n * (xp * xp_d + yp * yp_d), rho2 * rho2)
          + prm.lambda2 * tca_d)
    a21 = ops.div(yp, rho2)
    # arrival: theta_a := theta_r (13) -> theta_ca = theta_e, row 2 becomes (0, -1)
    arrived = rho2 <= r_arr * r_arr  # r_arr = 0 (smc-paper): exactly on the point, (13)
    tca = ops.where(arrived, the, tca)
    tca_d = ops.where(arrived, the_d, tca_d)
    c2 = ops.where(arrived, alr + prm.lambda2 * the_d, c2)
    a21 = ops.where(arrived, 0.0, a21)
    s1 = xe_d + prm.lambda1 * xe
    s2 = tca_d + prm.lambda2 * tca
    c1 = ye_d * w + ar * ce - vr * se * the_d + prm.lambda1 * xe_d
    return s1, s2, c1, c2, a21, -1.0 + 0.0 * a21, tca, d_d


def _surfaces_atan(ops: Any, e: tuple[Any, ...], robot: tuple[Any, ...], ref: Any,
                   prm: Any) -> tuple[Any, ...]:
    """Surface built on (12): sigma2 = th_e + atan(v_r y_e), s2 = sigma2_dot + sigma2."""
    xe, ye, the, ce, se = e
    v, w = robot[3], robot[4]
    vr, wr, ar, alr = ref.v, ref.w, ref.a, ref.alpha
    xe_d, ye_d, the_d = ye * w - v + vr * ce, -xe * w + vr * se, wr - w  # (4)
    q = vr * ye
    g = 1.0 / (1.0 + q * q)
    q_d = ar * ye + vr * ye_d
    ye_dd0 = -xe_d * w + ar * se + vr * ce * the_d
    sig = the + ops.atan(q)
    sig_d = the_d + g * q_d
    c2 = (alr + g * (2.0 * ar * ye_d + vr * ye_dd0) - 2.0 * q * g * g * q_d * q_d
          + prm.lambda2 * sig_d)
    s1 = xe_d + prm.lambda1 * xe
    s2 = sig_d + prm.lambda2 * sig
    c1 = ye_d * w + ar * ce - vr * se * the_d + prm.lambda1 * xe_d
    a22 = -(1.0 + g * vr * xe)
    return s1, s2, c1, c2, 0.0 * a22, a22, sig, 0.0 * a22


def apply_limits(ops: Any, vdot: Any, wdot: Any, v: Any, w: Any,
                 prm: Any) -> tuple[Any, Any, Any, Any, Any]:
    """
    Saturate the accelerations, the velocities reached in one period and the torques.

    Returns (vdot, wdot, tau_r, tau_l, saturation bits). The torques are the
    computed torque (9) of the saturated accelerations; if a torque limit cuts
    them, the accelerations are recomputed from the cut torques, so the record
    says what the robot will be asked for.
    """
    lim = prm.limits
    sat = 0 * (vdot == vdot)
    if lim.vdot_max > 0.0:
        sat = sat + SAT_VDOT * (ops.abs(vdot) > lim.vdot_max)
        vdot = ops.clip(vdot, -lim.vdot_max, lim.vdot_max)
    if lim.wdot_max > 0.0:
        sat = sat + SAT_WDOT * (ops.abs(wdot) > lim.wdot_max)
        wdot = ops.clip(wdot, -lim.wdot_max, lim.wdot_max)
    if lim.v_max > 0.0:
        lo, hi = (-lim.v_max - v) / prm.dt, (lim.v_max - v) / prm.dt
        sat = sat + SAT_V * ((vdot < lo) | (vdot > hi))
        vdot = ops.clip(vdot, ops.minimum(lo, 0.0), ops.maximum(hi, 0.0))
    if lim.w_max > 0.0:
        lo, hi = (-lim.w_max - w) / prm.dt, (lim.w_max - w) / prm.dt
        sat = sat + SAT_W * ((wdot < lo) | (wdot > hi))
        wdot = ops.clip(wdot, ops.minimum(lo, 0.0), ops.maximum(hi, 0.0))
    tau_r, tau_l = torque_from_accel(vdot, wdot, prm.robot)
    if lim.tau_max > 0.0:
        tm = lim.tau_max
        over = ops.maximum(ops.abs(tau_r), ops.abs(tau_l))
        cut = over > tm
        sat = sat + SAT_TAU * cut
        # scale both torques together: keeps the ratio (the curvature of the push)
        scale = ops.where(cut, ops.div(tm, over), 1.0)
        tau_r, tau_l = tau_r * scale, tau_l * scale
        vdot, wdot = accel_from_torque(tau_r, tau_l, prm.robot)
    return vdot, wdot, tau_r, tau_l, sat


def control(robot: tuple[Any, ...], ref: Any, memory: Any, prm: Any,
            ops: Any = SCALAR) -> Command:
    """
    One control step.

    ``robot`` = (x [m], y [m], theta [rad], v [m/s], w [rad/s]); ``ref`` any
    object with the fields of ``Reference``; ``memory`` the aim-point offset d
    [m] (see :func:`initial_memory`). For the SMC controllers the law (28) is
    solved exactly: requiring sdot_i = D_i (the reaching law with the robust
    term) gives the linear system (PAPER-NOTES section 3)::

        -vdot + y_e wdot   = D1 - C1
        A21 vdot + A22 wdot = D2 - C2

    whose solution (vdot, wdot) = zdot_r + u is the commanded acceleration.
    """
    xc, yc, thc, v, w = robot
    e = posture_error_cs(ops, xc, yc, thc, ref.x, ref.y, ref.theta)
    xe, ye, the, ce, se = e
    if prm.controller == 'kanayama':
        vc = ref.v * ce + prm.kx * xe
        wc = ref.w + ref.v * (prm.ky * ye + prm.kth * se)
        s1, s2 = vc - v, wc - w
        vdot_c = ref.a + prm.kv * s1
        wdot_c = ref.alpha + prm.kw * s2
        zero = 0.0 * s1
        tca, det, r1, r2, d_d, sat0 = the, zero + 1.0, zero, zero, zero, 0
    else:
        if prm.controller == 'smc-atan':
            s1, s2, c1, c2, a21, a22, tca, d_d = _surfaces_atan(ops, e, robot, ref, prm)
        else:
            s1, s2, c1, c2, a21, a22, tca, d_d = _surfaces_approach(ops, e, robot, ref, memory,
                                                                    prm)
        d1, r1 = reaching_law(ops, s1, prm.k1, prm.l1, prm)
        d2, r2 = reaching_law(ops, s2, prm.k2, prm.l2, prm)
        b1, b2 = d1 - c1, d2 - c2
        det = -a22 - ye * a21
        det_min = approach_options(prm)[2]
        small = ops.abs(det) < det_min  # never with det_min = 0 (smc-paper)
        sat0 = SAT_DET * small
        det_f = ops.where(small, ops.where(det < 0.0, -det_min, det_min), det)
        vdot_c = ops.div(a22 * b1 - ye * b2, det_f)
        wdot_c = ops.div(-a21 * b1 - b2, det_f)
    vdot, wdot, tau_r, tau_l, sat = apply_limits(ops, vdot_c, wdot_c, v, w, prm)
    theta_a = wrap_angle(ops, tca + thc)
    return Command(vdot, wdot, tau_r, tau_l, vdot - ref.a, wdot - ref.alpha,
                   xe, ye, the, theta_a, tca, s1, s2, r1, r2, det, d_d, sat + sat0)
