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

The actuator limits applied after the law are :mod:`smc_tracker.core.limits`;
the laws for a resting reference (parking, hold) and the choice of mode are
:mod:`smc_tracker.core.rest`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
import math
from typing import Any, NamedTuple

import numpy as np

from smc_tracker.core.limits import apply_limits, LimitParams, SAT_DET, SAT_V, traction_warning
from smc_tracker.core.model import posture_error_cs, RobotParams
from smc_tracker.core.ops import all_true, any_true, NUMPY, SCALAR, wrap_angle
from smc_tracker.core.ranges import in_range, PARAM_RANGES, range_text
from smc_tracker.core.rest import (hold_law, MODE_ALIGN, MODE_HELD, MODE_TRACK, park_angles,
                                   park_law, reference_at_rest, rest_enabled, select_mode,
                                   travel_direction)
from smc_tracker.errors import BadConfigError

__all__ = [
    'CONTROLLERS', 'LAWS', 'SIM_DT', 'ControllerParams', 'Command', 'Memory',
    'control', 'reaching_law', 'initial_memory', 'advance_memory', 'approach_options',
    'as_memory',
    # defined in core.limits and core.rest; named here too for the modules of ros/ and
    # cli/ that import them from this one
    'LimitParams', 'apply_limits', 'MODE_TRACK', 'SAT_V', 'traction_warning',
]

CONTROLLERS = ('smc', 'smc-paper', 'smc-atan', 'kanayama')
LAWS = ('sign', 'power', 'proposed')
# [s] the default control period of ControllerParams and of the offline simulation (the
# paper's 1 kHz; a node's default period is the parameter schema's, 0.01 s)
SIM_DT = 0.001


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
    boundary_layer: float = 0.0   # [periods] n: sgn(s) -> sat(s / B), B = n dt (k + l) (0: sgn)
    observer_bandwidth: float = 0.0  # [1/s] L of the disturbance observer (0: off)
    kx: float = 3.0               # [1/s] Kanayama
    ky: float = 9.0               # [1/m^2] Kanayama
    kth: float = 6.0              # [1/m] Kanayama
    kv: float = 20.0              # [1/s] velocity loop of kanayama
    kw: float = 20.0              # [1/s] velocity loop of kanayama
    rest_radius: float = 1.0      # [m] park within this distance of a resting reference (0: off)
    rest_k_rho: float = 3.0       # [1/s] gamma of the parking law: v_c = gamma rho cos(a)
    rest_k_alpha: float = 10.0    # [1/s] k of the parking law: w_c = k a + ...
    rest_k_phi: float = 3.0       # h of the parking law (weight of the final-heading angle)
    rest_kv: float = 40.0         # [1/s] linear gain of the parking velocity loop
    rest_kw: float = 40.0         # [1/s] linear gain of the parking turn-rate loop
    rest_boundary: float = 0.0    # [m/s, rad/s] parking/hold boundary layer B (0: 4 l dt)
    rest_switch: float = 0.5      # margin on V for a forward/backward frame switch
    hold_k_x: float = 10.0        # [1/s] hold law v_c = hold_k_x x_e
    hold_k_theta: float = 20.0    # [1/s] hold law w_c = hold_k_theta theta_e
    hold_radius: float = 0.005    # [m] hold law within this distance (left at twice it)
    hold_heading: float = 0.01    # [rad] held (not aligning) within it (left at twice it)
    dt: float = SIM_DT            # [s] control period (for velocity limits)
    limits: LimitParams = LimitParams()
    robot: RobotParams = RobotParams()

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            msg = f'controller must be one of {", ".join(CONTROLLERS)}; got {self.controller!r}'
            raise BadConfigError(msg)
        if self.law not in LAWS:
            msg = f'law must be one of {", ".join(LAWS)}; got {self.law!r}'
            raise BadConfigError(msg)
        for f in fields(self):
            if f.name in ('controller', 'law', 'limits', 'robot'):
                continue
            val = getattr(self, f.name)
            if isinstance(val, bool) or not isinstance(val, (int, float)) \
                    or not math.isfinite(val):
                msg = f'{f.name} must be a finite number, got {val!r}'
                raise BadConfigError(msg)
            if not in_range(val, PARAM_RANGES[f.name]):
                msg = f'{f.name} must be in {range_text(PARAM_RANGES[f.name])}, got {val!r}'
                raise BadConfigError(msg)

    def with_(self, **kw: Any) -> ControllerParams:
        """Copy with some fields replaced (validated again)."""
        return replace(self, **kw)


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
    mode: Any          # MODE_TRACK, MODE_PARK or MODE_HELD (int or int array)
    direction: Any     # +1 driving forward, -1 reversing (the working frame)
    f1_hat: Any = 0.0  # [m/s^2] disturbance observer: estimate of f1, added to vdot
    f2_hat: Any = 0.0  # [rad/s^2] estimate of f2, added to wdot
    q1: Any = 0.0      # [m/s^2] observer state q = f_hat + L v used this step
    q2: Any = 0.0      # [rad/s^2] q = f_hat + L w
    q1_dot: Any = 0.0  # [m/s^3] its rate L (vdot - f1_hat) (memory update)
    q2_dot: Any = 0.0  # [rad/s^3]


class Memory(NamedTuple):
    """What a controller carries from one step to the next (floats or arrays)."""

    d: Any             # [m] aim-point offset (approach-angle controllers)
    mode: Any          # MODE_* of the previous step
    direction: Any     # +1 / -1: working frame of the previous step
    q1: Any = math.nan  # [m/s^2] disturbance observer state (nan: not started, f_hat = 0)
    q2: Any = math.nan  # [rad/s^2]


def reaching_law(ops: Any, s: Any, k: Any, robust: Any, prm: Any) -> tuple[Any, Any]:
    """
    Reaching law plus robust term: D = -(k R(s) + l) sgn(s); returns (D, R).

    (18) ``sign``:  R = 1.
    (20) ``power``: R = |s|^alpha_power.
    (21) ``proposed`` (corrected, docs/paper.md section 3):
         R = |s|^alpha / (P + (1 - P) exp(-beta |s|^gamma)).

    With ``boundary_layer`` n > 0 (not for ``smc-paper``) the switching is
    linear inside a layer of B = n dt (k + l):
    D = -(k R(max(|s|, B)) + l) sat(s / B). Outside it D is the law above;
    inside, D = -g s with g = (k R(B) + l) / B <= 1 / (n dt) while R(B) <= 1
    (docs/design.md section 5.5), so the sampled loop does not chatter.
    """
    a = ops.abs(s)
    n = 0.0 if prm.controller == 'smc-paper' else prm.boundary_layer
    if not any_true(ops, n > 0.0):   # sgn(s), as published
        r = _r_law(ops, a, prm)
        return -(k * r + robust) * ops.sign(s), r
    layer = n > 0.0
    b = ops.where(layer, n * prm.dt * (k + robust), 1.0)
    r = _r_law(ops, ops.where(layer, ops.maximum(a, b), a), prm)
    return -(k * r + robust) * ops.where(layer, ops.clip(s / b, -1.0, 1.0), ops.sign(s)), r


def _r_law(ops: Any, a: Any, prm: Any) -> Any:
    """Return R(|s|) of the law ``prm.law`` (a string, or law codes in a mixed batch)."""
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
    return r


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


def initial_memory(ref: Any, prm: Any) -> Memory:
    """Memory at the start: aim-point offset d = lookahead_time * |v_r| [m], tracking."""
    if prm.controller not in ('smc', 'smc-paper'):
        d = ref.v * 0.0
    else:
        d = approach_options(prm)[0] * abs(ref.v)
    ops = NUMPY if isinstance(ref.v, np.ndarray) else SCALAR   # a batch of references too
    return Memory(d, MODE_TRACK, travel_direction(ops, ref, 1))


def as_memory(memory: Any) -> Memory:
    """Accept a bare aim-point offset d [m] (tracking forward) as a Memory."""
    if isinstance(memory, Memory):
        return memory
    return Memory(memory, MODE_TRACK, 1)


def advance_memory(memory: Any, cmd: Command, dt: float) -> Memory:
    """Memory after one control period (explicit Euler of the aim-point filter)."""
    mem = as_memory(memory)
    return Memory(mem.d + dt * cmd.d_dot, cmd.mode, cmd.direction,
                  cmd.q1 + dt * cmd.q1_dot, cmd.q2 + dt * cmd.q2_dot)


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
    if any_true(ops, arrived):
        tca = ops.where(arrived, the, tca)
        tca_d = ops.where(arrived, the_d, tca_d)
        c2 = ops.where(arrived, alr + prm.lambda2 * the_d, c2)
        a21 = ops.where(arrived, 0.0, a21)
    s1 = xe_d + prm.lambda1 * xe
    s2 = tca_d + prm.lambda2 * tca
    c1 = xe_dd0 + prm.lambda1 * xe_d   # ye_d w + ar ce - vr se the_d + lambda1 xe_d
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


def _track(ops: Any, e: tuple[Any, ...], robot: tuple[Any, ...], ref: Any, d: Any,
           prm: Any) -> tuple[Any, ...]:
    """
    Tracking law in the working frame (robot, reference and errors already mirrored).

    Returns (vdot, wdot, s1, s2, theta_ca, r1, r2, det, d_dot, sat bits).
    """
    xe, ye, the, ce, se = e
    v, w = robot[3], robot[4]
    if prm.controller == 'kanayama':
        vc = ref.v * ce + prm.kx * xe
        wc = ref.w + ref.v * (prm.ky * ye + prm.kth * se)
        s1, s2 = vc - v, wc - w
        zero = 0.0 * s1
        return (ref.a + prm.kv * s1, ref.alpha + prm.kw * s2, s1, s2, the, zero, zero,
                zero + 1.0, zero, 0)
    if prm.controller == 'smc-atan':
        s1, s2, c1, c2, a21, a22, tca, d_d = _surfaces_atan(ops, e, robot, ref, prm)
    else:
        s1, s2, c1, c2, a21, a22, tca, d_d = _surfaces_approach(ops, e, robot, ref, d, prm)
    d1, r1 = reaching_law(ops, s1, prm.k1, prm.l1, prm)
    d2, r2 = reaching_law(ops, s2, prm.k2, prm.l2, prm)
    b1, b2 = d1 - c1, d2 - c2
    det = -a22 - ye * a21
    det_min = approach_options(prm)[2]
    small = ops.abs(det) < det_min  # never with det_min = 0 (smc-paper)
    det_f = ops.where(small, ops.where(det < 0.0, -det_min, det_min), det)
    vdot_c = ops.div(a22 * b1 - ye * b2, det_f)
    wdot_c = ops.div(-a21 * b1 - b2, det_f)
    return vdot_c, wdot_c, s1, s2, tca, r1, r2, det, d_d, SAT_DET * small


def _mirror(ops: Any, robot: tuple[Any, ...], ref: Any, e: tuple[Any, ...],
            dirn: Any) -> tuple[Any, ...]:
    """
    Robot, reference and errors in the working frame of ``dirn``.

    Reversing (dirn = -1) is forward driving of a robot whose heading is
    theta + pi and whose speed is -v: x_e, y_e change sign, theta_e and its
    cos/sin do not; v_r and a_r change sign, w_r and alpha_r do not.
    """
    flip = ops.where(dirn < 0, ops.pi, 0.0)
    rob = (robot[0], robot[1], robot[2] + flip, dirn * robot[3], robot[4])
    rf = ref._replace(theta=ref.theta + flip, v=dirn * ref.v, a=dirn * ref.a) \
        if hasattr(ref, '_replace') else _RefView(ref, flip, dirn)
    return rob, rf, (dirn * e[0], dirn * e[1], e[2], e[3], e[4])


class _RefView:
    """Mirrored view of any reference-like object (fields x, y, theta, v, w, a, alpha)."""

    def __init__(self, ref: Any, flip: Any, dirn: Any) -> None:
        self.t, self.x, self.y, self.w, self.alpha = ref.t, ref.x, ref.y, ref.w, ref.alpha
        self.theta = ref.theta + flip
        self.v = dirn * ref.v
        self.a = dirn * ref.a


def control(robot: tuple[Any, ...], ref: Any, memory: Any, prm: Any,
            ops: Any = SCALAR) -> Command:
    """
    One control step.

    ``robot`` = (x [m], y [m], theta [rad], v [m/s], w [rad/s]); ``ref`` any
    object with the fields of ``Reference``; ``memory`` a :class:`Memory`
    (see :func:`initial_memory`; a bare aim-point offset d [m] is accepted).
    For the SMC controllers the law (28) is solved exactly: requiring
    sdot_i = D_i (the reaching law with the robust term) gives the linear
    system (docs/paper.md, the coupled derivative terms)::

        -vdot + y_e wdot   = D1 - C1
        A21 vdot + A22 wdot = D2 - C2

    whose solution (vdot, wdot) = zdot_r + u is the commanded acceleration.
    For ``smc`` and ``kanayama`` a reversing reference (v_r < 0) is tracked
    by the same law in the mirrored frame, and a resting reference by the
    parking and hold laws (docs/design.md section 4); ``mode`` and
    ``direction`` of the Command say which was used.
    """
    mem = as_memory(memory)
    xc, yc, thc, v, w = robot
    e = posture_error_cs(ops, xc, yc, thc, ref.x, ref.y, ref.theta)
    xe, ye, the = e[0], e[1], e[2]
    rest_on = rest_enabled(prm)
    if any_true(ops, rest_on & reference_at_rest(ops, ref)):
        ang = park_angles(ops, robot, ref)
        mode, dirn = select_mode(ops, mem, e, ang, ref, prm)
    elif any_true(ops, rest_on):   # select_mode's answer while no reference rests
        mode, dirn = MODE_TRACK + 0 * mem.mode, travel_direction(ops, ref, mem.direction)
    else:
        mode, dirn = MODE_TRACK + 0 * mem.mode, 1 + 0 * mem.mode
    tracking = mode == MODE_TRACK
    # the tracking law, where some run tracks (the aim-point filter runs always)
    if all_true(ops, dirn > 0):
        rob_w, ref_w, e_w = robot, ref, e
    else:
        rob_w, ref_w, e_w = _mirror(ops, robot, ref, e, dirn)
    if prm.controller == 'smc' and not any_true(ops, tracking):
        # no run tracks: every output of the tracking law is replaced below by the
        # parking or hold law's; only its aim-point filter runs (_surfaces_approach's d_d)
        d_d = (approach_options(prm)[0] * ops.abs(ref_w.v) - mem.d) / prm.lookahead_filter
        vdot_w = wdot_c = s1 = s2 = tca = r1 = r2 = det = 0.0 * d_d
        sat0 = 0
    else:
        vdot_w, wdot_c, s1, s2, tca, r1, r2, det, d_d, sat0 = _track(ops, e_w, rob_w, ref_w,
                                                                     mem.d, prm)
    vdot_c = dirn * vdot_w
    if not all_true(ops, tracking):
        p_vd, p_wd, p_s1, p_s2, p_a = park_law(ops, robot, ang, dirn, prm)
        h_vd, h_wd, h_s1, h_s2 = hold_law(ops, robot, e, prm)
        held = (mode == MODE_HELD) | (mode == MODE_ALIGN)   # the hold law
        vdot_c = ops.where(tracking, vdot_c, ops.where(held, h_vd, p_vd))
        wdot_c = ops.where(tracking, wdot_c, ops.where(held, h_wd, p_wd))
        s1 = ops.where(tracking, s1, ops.where(held, h_s1, p_s1))
        s2 = ops.where(tracking, s2, ops.where(held, h_s2, p_s2))
        tca = ops.where(tracking, tca, ops.where(held, the, p_a))
        r1 = ops.where(tracking, r1, 0.0)
        r2 = ops.where(tracking, r2, 0.0)
        det = ops.where(tracking, det, 1.0)
        sat0 = ops.where(tracking, sat0, 0)
    # disturbance observer (docs/design.md section 5): f_hat = q - L z, q_dot = L (a - f_hat)
    # with a the commanded acceleration, so that f_hat_dot = L (f - f_hat); a = a_law + f_hat
    gain = prm.observer_bandwidth
    q1 = ops.where(mem.q1 != mem.q1, gain * v, mem.q1)   # nan: not started, f_hat = 0
    q2 = ops.where(mem.q2 != mem.q2, gain * w, mem.q2)
    f1_hat, f2_hat = q1 - gain * v, q2 - gain * w
    vdot, wdot, tau_r, tau_l, sat = apply_limits(ops, vdot_c + f1_hat, wdot_c + f2_hat, v, w,
                                                 prm)
    flip = ops.where(dirn < 0, ops.pi, 0.0)
    theta_a = wrap_angle(ops, tca + thc + flip)
    return Command(vdot, wdot, tau_r, tau_l, vdot - ref.a, wdot - ref.alpha,
                   xe, ye, the, theta_a, tca, s1, s2, r1, r2, det, d_d, sat + sat0,
                   mode, dirn, f1_hat, f2_hat, q1, q2, gain * (vdot - f1_hat),
                   gain * (wdot - f2_hat))
