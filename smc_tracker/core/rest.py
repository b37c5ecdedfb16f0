"""
Laws for a resting reference: the parking law, the hold law, and the choice among them.

When the reference stands still (:func:`reference_at_rest`) the tracking law
gives way, for ``smc`` and ``kanayama`` (:func:`rest_enabled`), to the
polar parking law (:func:`park_law`, Lyapunov function V of
:func:`parking_velocity`) and, on the spot, to the hold law
(:func:`hold_law`), linear in the posture error; :func:`select_mode` picks
the mode and the working frame (forward or backward) of each step
(docs/design.md section 4).
"""

from __future__ import annotations

from typing import Any, TYPE_CHECKING

from smc_tracker.core.ops import any_true, SCALAR, wrap_angle

if TYPE_CHECKING:
    from smc_tracker.core.controllers import Memory

__all__ = ['MODE_TRACK', 'MODE_PARK', 'MODE_HELD', 'MODE_ALIGN', 'MODE_NAMES', 'REST_EPS',
           'rest_enabled', 'reference_at_rest', 'travel_direction', 'park_angles', 'park_law',
           'boundary_layers', 'parking_velocity', 'hold_law', 'select_mode']

# Command.mode: tracking law, parking law (resting reference), held (inside the hold band:
# position and heading), align (on the spot, turning to the rest heading under the hold law)
MODE_TRACK, MODE_PARK, MODE_HELD, MODE_ALIGN = 0, 1, 2, 3
MODE_NAMES = ('track', 'park', 'held', 'align')
# a reference is at rest when |v_r|, |w_r|, |a_r|, |alpha_r| are all at most this
REST_EPS = 1e-9


def rest_enabled(prm: Any) -> Any:
    """
    Whether the rest/reverse logic is on: ``smc`` and ``kanayama`` (docs/design.md section 4).

    ``smc-paper`` and ``smc-atan`` stay the laws as published. A batch may
    carry an array ``rest_on`` (set by the simulator for mixed batches).
    """
    on = getattr(prm, 'rest_on', None)
    if on is not None:
        return on
    return prm.controller in ('smc', 'kanayama')


def reference_at_rest(ops: Any, ref: Any) -> Any:
    """Return where the reference stands still: v_r, w_r, a_r, alpha_r within REST_EPS."""
    return ((ops.abs(ref.v) <= REST_EPS) & (ops.abs(ref.w) <= REST_EPS)
            & (ops.abs(ref.a) <= REST_EPS) & (ops.abs(ref.alpha) <= REST_EPS))


def travel_direction(ops: Any, ref: Any, prev: Any) -> Any:
    """+1 / -1 from the sign of v_r; at a cusp (v_r = 0) from a_r; else the previous one."""
    return ops.where(ref.v > REST_EPS, 1, ops.where(
        ref.v < -REST_EPS, -1, ops.where(ref.a > REST_EPS, 1, ops.where(
            ref.a < -REST_EPS, -1, prev))))


def _sinc_terms(ops: Any, a: Any) -> tuple[Any, Any]:
    """Return sin(a)/a and its derivative, with the series below |a| = 1e-4."""
    small = ops.abs(a) < 1e-4
    a_s = ops.where(small, 1.0, a)  # any non-zero value: the branch is not taken
    sinc = ops.where(small, 1.0 - a * a / 6.0, ops.sin(a_s) / a_s)
    dsinc = ops.where(small, -a / 3.0, (a_s * ops.cos(a_s) - ops.sin(a_s)) / (a_s * a_s))
    return sinc, dsinc


def park_angles(ops: Any, robot: tuple[Any, ...], ref: Any) -> tuple[Any, ...]:
    """
    Polar coordinates of the resting reference seen from the robot, forward frame.

    Returns (rho [m], psi [rad], alpha_f, phi_f): psi the bearing of the
    reference, alpha_f = psi - theta, phi_f = theta_r - psi (both wrapped), so
    that theta_e = alpha_f + phi_f. In the backward frame (theta + pi,
    theta_r + pi) alpha_b = alpha_f - pi and phi_b = phi_f + pi.
    """
    ex, ey = ref.x - robot[0], ref.y - robot[1]
    rho = ops.sqrt(ex * ex + ey * ey)
    psi = ops.atan2(ey, ex)
    return (rho, psi, wrap_angle(ops, psi - robot[2]), wrap_angle(ops, ref.theta - psi))


def _park_v(a: Any, f: Any, rho: Any, prm: Any) -> Any:
    """Lyapunov function V = rho^2 / 2 + (alpha^2 + h phi^2) / 2 of the parking law."""
    return 0.5 * rho * rho + 0.5 * (a * a + prm.rest_k_phi * f * f)


def park_law(ops: Any, robot: tuple[Any, ...], ang: tuple[Any, ...], frame: Any,
             prm: Any) -> tuple[Any, ...]:
    """
    Parking law towards a resting reference (docs/design.md section 4).

    Kinematic law in the working frame (``frame`` +1 forward, -1 backward:
    heading theta' = theta + pi, speed v' = -v)::

        v_c = gamma rho cos(a)
        w_c = k a + gamma cos(a) sin(a) / a (a - h phi)

    gives Vdot = -gamma rho^2 cos^2(a) - k a^2 <= 0 for V of :func:`_park_v`.
    A velocity loop with a boundary-layer robust term makes (v', w) follow it:
    ``vdot' = vdot_c + kv s_v + l1 sat(s_v / B)`` with s_v = v_c - v', and the
    same for w. Returns (vdot, wdot, s_v, s_w, alpha) with vdot in the robot's
    real frame.
    """
    rho, _, a_f, f_f = ang
    back = frame < 0
    a = ops.where(back, wrap_angle(ops, a_f - ops.pi), a_f)
    f = ops.where(back, wrap_angle(ops, f_f + ops.pi), f_f)
    v = frame * robot[3]
    w = robot[4]
    g_rho, g_a, h = prm.rest_k_rho, prm.rest_k_alpha, prm.rest_k_phi
    ca, sa = ops.cos(a), ops.sin(a)
    sinc, dsinc = _sinc_terms(ops, a)
    g = ca * sinc                      # cos(a) sin(a) / a
    dg = -sa * sinc + ca * dsinc
    v_c = g_rho * rho * ca
    w_c = g_a * a + g_rho * g * (a - h * f)
    # derivatives along the measured motion: rho_dot = -v cos a, a_dot = v sin a / rho - w,
    # phi_dot = -v sin a / rho (rho regularised by the hold radius in the feed-forward only)
    rho_s = ops.sqrt(rho * rho + prm.hold_radius * prm.hold_radius)
    psi_d = v * sa / rho_s
    a_d = psi_d - w
    f_d = -psi_d
    v_c_d = g_rho * (-v + rho * w * sa)
    w_c_d = g_a * a_d + g_rho * (dg * a_d * (a - h * f) + g * (a_d - h * f_d))
    s_v, s_w = v_c - v, w_c - w
    b1, b2 = boundary_layers(ops, prm)
    vdot_w = v_c_d + prm.rest_kv * s_v + prm.l1 * ops.clip(s_v / b1, -1.0, 1.0)
    wdot = w_c_d + prm.rest_kw * s_w + prm.l2 * ops.clip(s_w / b2, -1.0, 1.0)
    return frame * vdot_w, wdot, s_v, s_w, a


def boundary_layers(ops: Any, prm: Any) -> tuple[Any, Any]:
    """
    Boundary layers (B1 [m/s], B2 [rad/s]) of the parking and hold robust terms.

    ``rest_boundary`` > 0 sets both; 0 (default) takes B_i = 4 l_i dt, so that
    the layer's gain l_i / B_i = 1 / (4 dt) is a quarter of the control rate:
    stiff at 1 kHz, still a well-damped discrete loop at 50-100 Hz.
    """
    auto = prm.rest_boundary <= 0.0
    b1 = ops.where(auto, ops.maximum(4.0 * prm.l1 * prm.dt, 1e-12), prm.rest_boundary)
    b2 = ops.where(auto, ops.maximum(4.0 * prm.l2 * prm.dt, 1e-12), prm.rest_boundary)
    return b1, b2


def parking_velocity(robot: tuple[Any, ...], ref: Any, frame: int, prm: Any,
                     ops: Any = SCALAR) -> tuple[Any, Any, Any]:
    """
    Return the kinematic parking law alone: (v_c [m/s], w_c [rad/s], V), real frame.

    v_c is the signed speed the robot should drive (negative: backwards in
    ``frame`` = -1), V the Lyapunov function of docs/design.md section 4.
    """
    ang = park_angles(ops, robot, ref)
    still = (robot[0], robot[1], robot[2], 0.0 * robot[3], 0.0 * robot[4])
    _, _, s_v, s_w, a = park_law(ops, still, ang, frame, prm)
    rho, _, a_f, f_f = ang
    f = ops.where(frame < 0, wrap_angle(ops, f_f + ops.pi), f_f)
    return frame * s_v, s_w, _park_v(a, f, rho, prm)


def hold_law(ops: Any, robot: tuple[Any, ...], e: tuple[Any, ...], prm: Any) -> tuple[Any, ...]:
    """
    Hold law inside the hold band: v_c = kx x_e, w_c = kth theta_e (real frame).

    Linear in the posture error (3), so a held robot does not react to the
    bearing of a point millimetres away; same velocity loop as :func:`park_law`.
    """
    xe, ye, the = e[0], e[1], e[2]
    v, w = robot[3], robot[4]
    v_c = prm.hold_k_x * xe
    w_c = prm.hold_k_theta * the
    v_c_d = prm.hold_k_x * (ye * w - v)        # xe_dot of (4) with v_r = 0
    w_c_d = -prm.hold_k_theta * w              # the_dot = w_r - w
    s_v, s_w = v_c - v, w_c - w
    b1, b2 = boundary_layers(ops, prm)
    vdot = v_c_d + prm.rest_kv * s_v + prm.l1 * ops.clip(s_v / b1, -1.0, 1.0)
    wdot = w_c_d + prm.rest_kw * s_w + prm.l2 * ops.clip(s_w / b2, -1.0, 1.0)
    return vdot, wdot, s_v, s_w


def select_mode(ops: Any, mem: Memory, e: tuple[Any, ...], ang: tuple[Any, ...], ref: Any,
                prm: Any) -> tuple[Any, Any]:
    """
    Mode and working frame of this step (docs/design.md section 4).

    Tracking while the reference moves (frame: the sign of v_r, at a cusp the
    sign of a_r). When it rests: parking from within ``rest_radius`` on
    (latched while it rests). On the spot (within ``hold_radius``, left at
    twice it) the polar parking law gives way to the hold law, whose
    coordinates stay defined at rho = 0: ``align`` while the heading is
    outside ``hold_heading``, ``held`` inside it (left at twice it). The
    parking frame is chosen on entry as the one with the smaller V and changed
    only when the other is smaller by ``rest_switch``.
    """
    rest = reference_at_rest(ops, ref) & rest_enabled(prm)
    rho, _, a_f, f_f = ang
    track_dir = travel_direction(ops, ref, mem.direction)
    if not any_true(ops, rest):
        return MODE_TRACK + 0 * mem.mode, track_dir
    the = ops.abs(e[2])
    prev = mem.mode
    was_track = prev == MODE_TRACK
    was_spot = (prev == MODE_HELD) | (prev == MODE_ALIGN)
    enter_park = was_track & (rho <= prm.rest_radius)
    resting = (~was_track) | enter_park if ops is not SCALAR else (not was_track) or enter_park
    on_spot = resting & ((rho <= prm.hold_radius) | (was_spot & (rho <= 2.0 * prm.hold_radius)))
    aligned = (the <= prm.hold_heading) | ((prev == MODE_HELD) & (the <= 2.0 * prm.hold_heading))
    mode = ops.where(rest & resting, ops.where(on_spot, ops.where(aligned, MODE_HELD, MODE_ALIGN),
                                               MODE_PARK), MODE_TRACK)
    v_f = _park_v(a_f, f_f, rho, prm)
    v_b = _park_v(wrap_angle(ops, a_f - ops.pi), wrap_angle(ops, f_f + ops.pi), rho, prm)
    best = ops.where(v_b < v_f, -1, 1)
    cur_v = ops.where(mem.direction < 0, v_b, v_f)
    oth_v = ops.where(mem.direction < 0, v_f, v_b)
    kept = ops.where(oth_v < cur_v - prm.rest_switch, -mem.direction, mem.direction)
    park_dir = ops.where(was_track | was_spot, best, kept)
    direction = ops.where(mode == MODE_TRACK, track_dir, ops.where(
        mode == MODE_PARK, park_dir, mem.direction))
    return mode, direction
