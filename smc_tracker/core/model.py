"""
Differential-drive robot: kinematics (2), errors (3)/(4), dynamics (7)/(8).

State vector ``x = [x, y, theta, v, w]``: position of the axle midpoint [m],
heading [rad], linear velocity [m/s], angular velocity [rad/s]. Input: wheel
torques ``tau = [tau_R, tau_L]`` [N m]. Disturbance ``f = [f1, f2]``
[m/s^2, rad/s^2] enters as in Assumption 1: ``tau_d = H f``.

Dynamic model (Fierro & Lewis 1997; docs/paper.md section 1): centre of mass on
the wheel axle, ``M = diag(m, m, I)``, ``V = 0``, and::

    H = [[m r / 2,  I r / (2 b)],
         [m r / 2, -I r / (2 b)]]

with ``r`` the wheel radius and ``b`` half the axle length (the paper's R).
``F`` of (7) is the wheel-joint friction (0 by default)::

    F_j = c phi_j + f_c sat(phi_j / PHI_EPS),   phi_R = (v + b w) / r,  phi_L = (v - b w) / r

(c ``friction_viscous`` [N m s/rad], f_c ``friction_coulomb`` [N m] per
wheel; the sign of the Coulomb term is smoothed over PHI_EPS so that a wheel
at rest does not chatter between +-f_c).

Integrator: classic fourth-order Runge-Kutta with the inputs held over the
step (zero-order hold, as a digital controller applies them). Over one step
``v`` and ``w`` are exactly linear in time, so the only truncation error is in
the pose, O(dt^5) per step: for dt = 1 ms, |v| <= 6 m/s, |w| <= 10 rad/s the
local error is below 1e-13 m at zero acceleration and about 2e-13 m with the
accelerations at their default limits (``test_model`` measures it against a
step-halved integration).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import numpy as np

from smc_tracker.core.ops import wrap_angle
from smc_tracker.core.ranges import in_range, range_text, ROBOT_RANGES
from smc_tracker.errors import BadConfigError

__all__ = [
    'RobotParams', 'h_matrix', 'torque_from_accel', 'accel_from_torque', 'friction_torque',
    'plant_accel', 'traction_force', 'G', 'PHI_EPS',
    'dynamics', 'step', 'posture_error', 'posture_error_cs', 'error_rates', 'yaw_to_quat',
    'quat_to_yaw', 'yaw_roundtrip',
]


G = 9.81          # [m/s^2] gravity
PHI_EPS = 0.05    # [rad/s] wheel speed over which the Coulomb friction's sign is smoothed


@dataclass(frozen=True)
class RobotParams:
    """Physical parameters of the differential-drive robot (a small fast robot)."""

    mass: float = 10.0            # [kg] m
    inertia: float = 0.3          # [kg m^2] I about the vertical axis
    wheel_radius: float = 0.05    # [m] r
    half_axle: float = 0.2        # [m] b: half the distance between the wheels
    mu: float = 0.8               # wheel-ground friction coefficient (traction m g mu)
    friction_viscous: float = 0.0  # [N m s/rad] c: viscous friction of each wheel joint
    friction_coulomb: float = 0.0  # [N m] f_c: Coulomb friction of each wheel joint

    def __post_init__(self) -> None:
        for name, rng in ROBOT_RANGES.items():
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, (int, float)) \
                    or not in_range(val, rng):
                msg = f'robot.{name} must be a finite number in {range_text(rng)}, got {val!r}'
                raise BadConfigError(msg)


def h_matrix(p: RobotParams) -> np.ndarray:
    """Inertia matrix H of the reduced dynamics (7): tau = H zdot + F."""
    a = p.mass * p.wheel_radius / 2.0
    c = p.inertia * p.wheel_radius / (2.0 * p.half_axle)
    return np.array([[a, c], [a, -c]])


def torque_from_accel(vdot: Any, wdot: Any, p: RobotParams) -> tuple[Any, Any]:
    """Compute the torque (9) with F = 0: [tau_R, tau_L] = H [vdot, wdot] [N m]."""
    a = p.mass * p.wheel_radius / 2.0
    c = p.inertia * p.wheel_radius / (2.0 * p.half_axle)
    return a * vdot + c * wdot, a * vdot - c * wdot


def accel_from_torque(tau_r: Any, tau_l: Any, p: RobotParams) -> tuple[Any, Any]:
    """Inverse of (7) with F = 0: vdot = (tau_R+tau_L)/(m r), wdot = b (tau_R-tau_L)/(I r)."""
    vdot = (tau_r + tau_l) / (p.mass * p.wheel_radius)
    wdot = p.half_axle * (tau_r - tau_l) / (p.inertia * p.wheel_radius)
    return vdot, wdot


def friction_torque(v: Any, w: Any, p: RobotParams) -> tuple[Any, Any]:
    """Return F of (7), the wheel-joint friction [tau_R, tau_L] [N m] at (v, w) (module text)."""
    if p.friction_viscous == 0.0 and p.friction_coulomb == 0.0:
        return 0.0 * v, 0.0 * v
    phi_r = (v + p.half_axle * w) / p.wheel_radius
    phi_l = (v - p.half_axle * w) / p.wheel_radius
    c, fc = p.friction_viscous, p.friction_coulomb
    return c * phi_r + fc * _sat(phi_r / PHI_EPS), c * phi_l + fc * _sat(phi_l / PHI_EPS)


def _sat(x: Any) -> Any:
    """Clip to [-1, 1] (floats or arrays)."""
    if isinstance(x, np.ndarray):
        return np.clip(x, -1.0, 1.0)
    return min(max(x, -1.0), 1.0)


def plant_accel(tau_r: Any, tau_l: Any, v: Any, w: Any, p: RobotParams) -> tuple[Any, Any]:
    """Accelerations (7) of a robot ``p`` under the torques: zdot = H^-1 (tau - F(v, w))."""
    f_r, f_l = friction_torque(v, w, p)
    return accel_from_torque(tau_r - f_r, tau_l - f_l, p)


def traction_force(p: RobotParams) -> float:
    """Largest ground force [N] of a wheel before it slips: m g mu / 2 (mass centre on axle)."""
    return 0.5 * p.mass * G * p.mu


def dynamics(t: float, x: np.ndarray, u: np.ndarray, p: RobotParams,
             f: np.ndarray | None = None) -> np.ndarray:
    """
    Right-hand side of (2) and (8): ``xdot = f(t, x, u, params)``.

    ``x`` has shape (5,) or (5, N); ``u = [tau_R, tau_L]`` shape (2,) or (2, N);
    ``f`` the disturbance [m/s^2, rad/s^2], same leading shape as ``u``:
    ``zdot = H^-1 (tau - F) - f``.
    """
    del t  # time-invariant
    vdot, wdot = accel_from_torque(u[0], u[1], p)
    if f is not None:
        vdot = vdot - f[0]
        wdot = wdot - f[1]
    th, v, w = x[2], x[3], x[4]
    return np.stack([v * np.cos(th), v * np.sin(th), w,
                     vdot + 0.0 * v, wdot + 0.0 * v])


def step(x: Any, accel: tuple[Any, Any], dt: float) -> Any:
    """
    Advance the state by ``dt`` [s] with the accelerations held (ZOH), RK4.

    ``x``: a sequence ``[x, y, theta, v, w]`` of floats or of arrays (N,);
    ``accel = (vdot, wdot)`` [m/s^2, rad/s^2], the true accelerations (after
    the disturbance). Returns a tuple of the same kind. The same function
    serves the nodes (floats) and the batched simulation (arrays). For large
    batches the headings of the RK4 stages are rotated from cos/sin(theta) by
    the small stage angles (Taylor series to the 8th order, exact to rounding
    for |angle| < 0.05 rad); otherwise every stage calls cos and sin.
    """
    px, py, th, v, w = x
    a, al = accel
    h2 = 0.5 * dt
    # stage velocities: v(t) and w(t) are linear in t
    v2, w2 = v + a * h2, w + al * h2
    v4, w4 = v + a * dt, w + al * dt
    d2, d3, d4 = h2 * w, h2 * w2, dt * w2  # stage heading offsets [rad]
    if isinstance(th, np.ndarray) and th.size >= _ROTATE_MIN_BATCH and np.all(
            (np.abs(d2) < 0.05) & (np.abs(d3) < 0.05) & (np.abs(d4) < 0.05)):
        c1, s1 = np.cos(th), np.sin(th)
        c2, s2 = _rotate(c1, s1, d2)
        c3, s3 = _rotate(c1, s1, d3)
        c4, s4 = _rotate(c1, s1, d4)
    else:
        if isinstance(th, np.ndarray) or isinstance(v, np.ndarray):
            sin: Any = np.sin
            cos: Any = np.cos
        else:
            sin, cos = math.sin, math.cos
        c1, s1 = cos(th), sin(th)
        c2, s2 = cos(th + d2), sin(th + d2)
        c3, s3 = cos(th + d3), sin(th + d3)
        c4, s4 = cos(th + d4), sin(th + d4)
    k = dt / 6.0
    nx = px + k * (v * c1 + 2.0 * v2 * (c2 + c3) + v4 * c4)
    ny = py + k * (v * s1 + 2.0 * v2 * (s2 + s3) + v4 * s4)
    nth = th + k * (w + 4.0 * w2 + w4)
    return nx, ny, nth, v4, w4


_ROTATE_MIN_BATCH = 512


def _rotate(c: np.ndarray, s: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return cos/sin of (theta + d) from cos/sin(theta), for |d| < 0.05 rad."""
    d2 = d * d
    sd = d * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0)))
    cd = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0 * (1.0 - d2 / 56.0)))
    return c * cd - s * sd, s * cd + c * sd


def posture_error(ops: Any, xc: Any, yc: Any, thc: Any,
                  xr: Any, yr: Any, thr: Any) -> tuple[Any, Any, Any]:
    """Posture error (3) in the robot frame; theta_e wrapped to [-pi, pi)."""
    return posture_error_cs(ops, xc, yc, thc, xr, yr, thr)[:3]


def posture_error_cs(ops: Any, xc: Any, yc: Any, thc: Any, xr: Any, yr: Any,
                     thr: Any) -> tuple[Any, Any, Any, Any, Any]:
    """
    Posture error (3) with cos and sin of theta_e: (xe, ye, the, cos the, sin the).

    cos/sin(theta_e) come from the angle-difference identities on the two
    headings' cos/sin, so a batch against one reference needs two array
    cos/sin calls instead of four.
    """
    c, s = ops.cos(thc), ops.sin(thc)
    cr, sr = ops.cos(thr), ops.sin(thr)
    dx, dy = xr - xc, yr - yc
    return (c * dx + s * dy, -s * dx + c * dy, wrap_angle(ops, thr - thc),
            cr * c + sr * s, sr * c - cr * s)


def error_rates(ops: Any, xe: Any, ye: Any, the: Any, v: Any, w: Any,
                vr: Any, wr: Any) -> tuple[Any, Any, Any]:
    """Error dynamics (4): (xe_dot, ye_dot, the_dot)."""
    return (ye * w - v + vr * ops.cos(the),
            -xe * w + vr * ops.sin(the),
            wr - w)


def yaw_to_quat(yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a rotation by ``yaw`` [rad] about z."""
    return 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)


def quat_to_yaw(qx: float, qy: float, qz: float, qw: float) -> float:
    """Yaw [rad] of a quaternion (ZYX convention, as tf2 getYaw)."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def yaw_roundtrip(yaw: Any) -> Any:
    """
    Yaw after the yaw -> quaternion -> yaw conversion a ROS message imposes.

    The offline simulation of a lockstep run passes its heading through this,
    so that it performs the same computation as the nodes.
    """
    if isinstance(yaw, np.ndarray):
        return np.array([quat_to_yaw(*yaw_to_quat(float(a))) for a in yaw.ravel()]
                        ).reshape(yaw.shape)
    return quat_to_yaw(*yaw_to_quat(float(yaw)))
