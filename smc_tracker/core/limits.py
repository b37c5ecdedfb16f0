"""
Actuator limits: what they are, how they saturate a command, what the robot's traction allows.

:class:`LimitParams` are the limits; :func:`apply_limits` saturates the law's
accelerations, the velocities reached in one period, the lateral acceleration
and the wheel torques, reporting each cut as a ``SAT_*`` bit;
:func:`traction_excess` names the limits that ask more than the wheels can
push before they slip.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from smc_tracker.core.model import (accel_from_torque, friction_torque, G, RobotParams,
                                    torque_from_accel, traction_force)
from smc_tracker.core.ranges import in_range, LIMIT_RANGES, range_text
from smc_tracker.errors import BadConfigError

__all__ = ['LimitParams', 'apply_limits', 'traction_excess', 'traction_warning',
           'SAT_V', 'SAT_W', 'SAT_VDOT', 'SAT_WDOT', 'SAT_TAU', 'SAT_DET', 'SAT_LAT']

# saturation bits reported in Command.saturation (SAT_DET: the tracking law floored the
# determinant of its 2x2 acceleration system; every other bit: a limit cut the command)
SAT_V, SAT_W, SAT_VDOT, SAT_WDOT, SAT_TAU, SAT_DET = 1, 2, 4, 8, 16, 32
SAT_LAT = 64   # the lateral acceleration |v w| (limits.a_lat_max)


@dataclass(frozen=True)
class LimitParams:
    """
    Actuator limits applied after the law; 0 disables a limit.

    The defaults are limits the default robot (``RobotParams``: 10 kg, 5 cm
    wheels, mu 0.8) can obey: tau_max below the traction torque
    r m g mu / 2 = 1.96 N m of a wheel, vdot_max below mu g = 7.85 m/s^2,
    wdot_max below m g mu b / I = 52 rad/s^2, a_lat_max (|v w|, the
    centripetal acceleration of a turn) below mu g (:func:`traction_excess`).
    v_max covers the paper's Condition 2, whose reference runs at 5 m/s;
    :meth:`experiment` are the larger limits of the paper's experiment.
    """

    v_max: float = 6.0        # [m/s]
    w_max: float = 10.0       # [rad/s]
    vdot_max: float = 7.0     # [m/s^2]
    wdot_max: float = 40.0    # [rad/s^2]
    tau_max: float = 1.8      # [N m] per wheel
    a_lat_max: float = 6.0    # [m/s^2] |v w| reached in one period

    def __post_init__(self) -> None:
        for f in fields(self):
            val = getattr(self, f.name)
            rng = LIMIT_RANGES[f.name]
            if isinstance(val, bool) or not isinstance(val, (int, float)) \
                    or not in_range(val, rng):
                msg = (f'limits.{f.name} must be a finite number in {range_text(rng)} '
                       f'(0 disables), got {val!r}')
                raise BadConfigError(msg)

    @classmethod
    def off(cls) -> LimitParams:
        """No limits at all."""
        return cls(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    @classmethod
    def experiment(cls) -> LimitParams:
        """
        Limits of the reproduced experiment: docs/experiment.md, design.md sections 1-2.

        v 6 m/s, w 10 rad/s, vdot 20 m/s^2, wdot 60 rad/s^2, tau 10 N m: the
        velocity steps of Condition 2 (5 -> 1.5 m/s) at 2 g, no lateral
        acceleration limit. More than the default robot's traction: an ideal
        robot, as the paper's simulation.
        """
        return cls(6.0, 10.0, 20.0, 60.0, 10.0, 0.0)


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
    a_lat = getattr(lim, 'a_lat_max', 0.0)
    if a_lat > 0.0:
        # |v' w'| <= a_lat with v' = v + vdot dt (vdot within its limits): the turn rate is
        # cut, |w'| <= a_lat / |v'| (|w'| never grows), the speed along the path kept;
        # beyond it (v grew) w is brought back, at most at wdot_max
        w_lat = a_lat / ops.maximum(ops.abs(v + vdot * prm.dt), 1e-9)
        lo, hi = (-w_lat - w) / prm.dt, (w_lat - w) / prm.dt
        sat = sat + SAT_LAT * ((wdot < lo) | (wdot > hi))
        wdot = ops.clip(wdot, lo, hi)
        if lim.wdot_max > 0.0:
            wdot = ops.clip(wdot, -lim.wdot_max, lim.wdot_max)
    tau_r, tau_l = torque_from_accel(vdot, wdot, prm.robot)   # (9): tau = H a + F
    f_r, f_l = friction_torque(v, w, prm.robot)
    tau_r, tau_l = tau_r + f_r, tau_l + f_l
    if lim.tau_max > 0.0:
        tm = lim.tau_max
        over = ops.maximum(ops.abs(tau_r), ops.abs(tau_l))
        cut = over > tm
        sat = sat + SAT_TAU * cut
        # scale both torques together: keeps the ratio (the curvature of the push)
        scale = ops.where(cut, ops.div(tm, over), 1.0)
        tau_r, tau_l = tau_r * scale, tau_l * scale
        vdot, wdot = accel_from_torque(tau_r - f_r, tau_l - f_l, prm.robot)
    return vdot, wdot, tau_r, tau_l, sat


def traction_excess(limits: LimitParams, robot: RobotParams) -> tuple[str, ...]:
    """
    Return the limits that ask more than the traction of ``robot`` (empty: none).

    A wheel slips when its ground force exceeds F = m g mu / 2 (centre of mass
    on the axle, :func:`~smc_tracker.core.model.traction_force`). Checked,
    each naming its parameters (a limit of 0, off, asks for any force):

    - ``limits.tau_max`` <= r F (the torque of one wheel at its traction);
    - ``limits.vdot_max`` <= 2 F / m = mu g (both wheels pushing);
    - ``limits.wdot_max`` <= 2 F b / I (the wheels pushing against each other).

    - ``limits.a_lat_max`` <= 2 F / m = mu g (the lateral force of a turn).

    Joint friction is left out (it makes the ground force smaller than the
    torque suggests: the check errs on the safe side).
    """
    f = traction_force(robot)
    m, r, b, inertia = robot.mass, robot.wheel_radius, robot.half_axle, robot.inertia
    out = []
    for name, val, bound, unit, how in (
            ('tau_max', limits.tau_max, r * f, 'N m',
             'robot.wheel_radius * robot.mass * g * robot.mu / 2'),
            ('vdot_max', limits.vdot_max, 2.0 * f / m, 'm/s^2', 'robot.mu * g'),
            ('wdot_max', limits.wdot_max, 2.0 * f * b / inertia, 'rad/s^2',
             'robot.mass * g * robot.mu * robot.half_axle / robot.inertia'),
            ('a_lat_max', limits.a_lat_max, 2.0 * f / m, 'm/s^2', 'robot.mu * g')):
        if val <= 0.0 or val > bound:
            got = 'off (0)' if val <= 0.0 else f'{val:g} {unit}'
            out.append(f'limits.{name} = {got} > {bound:.3g} {unit} = {how}')
    return tuple(out)


def traction_warning(limits: LimitParams, robot: RobotParams) -> str:
    """Return the one-line warning of :func:`traction_excess` ('' when the limits are within)."""
    excess = traction_excess(limits, robot)
    if not excess:
        return ''
    return (f'limits ask more than the traction of robot.mass = {robot.mass:g} kg with '
            f'robot.mu = {robot.mu:g} (g = {G:g} m/s^2): ' + '; '.join(excess)
            + ': the wheels may slip')
