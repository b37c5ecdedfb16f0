"""
The values an outgoing message carries, computed once for both encoders.

:mod:`~smc_tracker.wire.encode` (rclpy messages) and :mod:`~smc_tracker.wire.cdr`
(serialized bytes) write the same numbers: a message that would carry a NaN
or an infinity is refused here (:class:`NonFiniteError`), so no NaN leaves a
node; the odometry covariances, the wheel-torque layout and the
``controller_state`` row are made here. No rclpy.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

from smc_tracker.core.controllers import Command
from smc_tracker.errors import NonFiniteError
from smc_tracker.interface import (BRAKE_LABEL, CONTROLLER_STATE, CONTROLLER_STATE_FIELDS,
                                   STAMP_LABEL, WHEEL_TORQUES)

__all__ = ['NonFiniteError', 'finite', 'covariances', 'torque_layout', 'controller_state_data',
           'UNOBSERVED']

# covariance of an unobserved axis (z, roll, pitch) of the planar odometry
UNOBSERVED = 1e6

_FEEDBACK = ('cross_track', 'along_track', 'heading_error', 'remaining_distance',
             'remaining_time', 'time_scale')
_NO_FEEDBACK = (0.0, 0.0, 0.0, 0.0, 0.0, 1.0)


def finite(what: str, *values: float) -> None:
    """Raise :class:`NonFiniteError` naming ``what[i]`` if a value is NaN or infinite."""
    for i, v in enumerate(values):
        if not math.isfinite(v):
            msg = f'{what}[{i}] = {v!r} is not finite: message not published'
            raise NonFiniteError(msg)


def covariances(pose_variance: float, twist_variance: float) -> tuple[list[float], list[float]]:
    """Row-major 6x6 pose and twist covariances: diagonal 0, 1, 5 the variance, the rest 1e6."""
    pc = [0.0] * 36
    tc = [0.0] * 36
    for i in range(6):
        observed = i in (0, 1, 5)
        pc[7 * i] = pose_variance if observed else UNOBSERVED
        tc[7 * i] = twist_variance if observed else UNOBSERVED
    return pc, tc


def torque_layout(tau_r: float, tau_l: float, joint_order: Sequence[str],
                  stamp_ns: int | None, brake: bool
                  ) -> tuple[list[tuple[str, int, int]], list[float]]:
    """
    Wheel torques [N m] -> (layout dims as (label, size, stride), data in ``joint_order``).

    ``stamp_ns`` (the odometry stamp the command answers) rides in a second
    dimension of size 1 labelled ``stamp_ns:<int>``, ``brake`` in one labelled
    ``brake``; consumers that read only ``data`` are not affected.
    """
    by = {'right': float(tau_r), 'left': float(tau_l)}
    finite(WHEEL_TORQUES, by['right'], by['left'])
    dims = [(','.join(joint_order), 2, 2)]
    if stamp_ns is not None:
        dims.append((f'{STAMP_LABEL}{int(stamp_ns)}', 1, 1))
    if brake:
        dims.append((BRAKE_LABEL, 1, 1))
    return dims, [by[j] for j in joint_order]


def controller_state_data(t: float, cmd: Command | None, status: int, brake: bool,
                          rejected: int, held: bool, goal_reached: bool = False,
                          feedback: Sequence[float] | None = None) -> list[float]:
    """
    One control step -> the ``controller_state`` values in ``CONTROLLER_STATE_FIELDS`` order.

    ``cmd`` None gives zeros for the controller's signals (``direction`` +1);
    ``feedback`` None gives zeros and a time scale of 1. A non-finite value
    raises :class:`NonFiniteError`.
    """
    vals: dict[str, Any] = (cmd._asdict() if cmd is not None
                            else dict.fromkeys(CONTROLLER_STATE_FIELDS, 0.0))
    vals.setdefault('mode', 0.0)
    vals.setdefault('direction', 1.0)
    if cmd is None:
        vals['direction'] = 1.0
    vals['t'] = t
    vals['status'] = status
    vals['brake'] = 1.0 if brake else 0.0
    vals['rejected'] = rejected
    vals['held'] = 1.0 if held else 0.0
    vals['goal_reached'] = 1.0 if goal_reached else 0.0
    vals.update(zip(_FEEDBACK, feedback if feedback is not None else _NO_FEEDBACK))
    data = [float(vals[k]) for k in CONTROLLER_STATE_FIELDS]
    finite(CONTROLLER_STATE, *data)
    return data
