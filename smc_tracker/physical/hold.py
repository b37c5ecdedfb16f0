"""
A parked robot stays parked on the physical robot: the hold after the end of a track.

The tracks of :mod:`smc_tracker.analysis.park_hold` (circle, condition2,
arrive, parking, bay) driven on ``physical_robot`` in lockstep
(:func:`~smc_tracker.physical.drive.drive`), in torque or cmd_vel mode, the
robot starting at rest on the start pose of the track and running to 13 s
after its end. Measured as the offline check measures it, against the
encoder odometry (what the controller holds) and against the ground truth:

- the largest distance [m] and heading error [rad] from the end pose over
  [t_end + 3, t_end + 13] s (the 10 s hold);
- the largest heading error from the rest heading once the robot has been
  inside the hold band (``hold_radius`` and ``hold_heading``) after the end;
  and the same once it has been inside it at rest (speed at most
  ``REST_SPEED``): a robot still at speed when the reference stops (the
  circle ends at 1 m/s) passes through the band, overshoots and is parked
  back, and the first figure counts that return.

The physics has no random disturbance: one run per track and mode is the
figure (deterministic).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Mapping

import numpy as np

from smc_tracker.analysis.park_hold import (HEAD_TOL, HOLD_FOR, HOLD_FROM, POS_TOL, SWING_TOL,
                                            track)
from smc_tracker.core.controllers import ControllerParams
from smc_tracker.physical.drive import drive
from smc_tracker.physical.loop import physical_loop_from_flat

__all__ = ['PhysicalHold', 'physical_hold', 'REST_SPEED']

REST_SPEED = 0.01   # [m/s] at rest in the band: |v| at most this (and |w| b at most it)


@dataclass(frozen=True)
class PhysicalHold:
    """The hold of one track on the physical robot, odometry and ground truth."""

    track: str
    mode: str                  # 'torque' or 'cmd_vel'
    pos_max: float             # [m] odometry from the end pose over the hold
    head_max: float            # [rad]
    swing_max: float           # [rad] from the rest heading once inside the band (inf: never)
    rest_swing_max: float      # [rad] the same once inside it at rest
    true_pos_max: float        # [m] ground truth from the end pose over the hold
    true_head_max: float       # [rad]
    true_swing_max: float      # [rad]
    true_rest_swing_max: float  # [rad]

    @property
    def passed(self) -> bool:
        """Whether the odometry meets the three bounds of analysis.park_hold."""
        return (self.pos_max <= POS_TOL and self.head_max <= HEAD_TOL
                and self.swing_max <= SWING_TOL)

    def as_dict(self) -> dict[str, Any]:
        """Return the fields and ``passed`` as a plain dict."""
        return {'track': self.track, 'mode': self.mode, 'passed': self.passed,
                'pos_max_m': self.pos_max, 'head_max_rad': self.head_max,
                'swing_max_rad': self.swing_max, 'rest_swing_max_rad': self.rest_swing_max,
                'true_pos_max_m': self.true_pos_max,
                'true_head_max_rad': self.true_head_max,
                'true_swing_max_rad': self.true_swing_max,
                'true_rest_swing_max_rad': self.true_rest_swing_max}


def _measure(t: np.ndarray, pose: np.ndarray, end: Any, t_end: float,
             prm: ControllerParams) -> tuple[float, ...]:
    pos = np.hypot(pose[:, 0] - end.x, pose[:, 1] - end.y)
    head = np.abs(np.remainder(pose[:, 2] - end.theta + np.pi, 2.0 * np.pi) - np.pi)
    win = (t >= t_end + HOLD_FROM - 1e-9) & (t <= t_end + HOLD_FROM + HOLD_FOR + 1e-9)
    inside = (t >= t_end - 1e-9) & (pos <= prm.hold_radius) & (head <= prm.hold_heading)
    still = (np.abs(pose[:, 3]) <= REST_SPEED) \
        & (np.abs(pose[:, 4]) * prm.robot.half_axle <= REST_SPEED)
    swings = []
    for band in (np.nonzero(inside)[0], np.nonzero(inside & still)[0]):
        swings.append(float(np.max(head[band[0]:])) if len(band) else math.inf)
    return float(np.max(pos[win])), float(np.max(head[win])), *swings


def physical_hold(name: str, params: ControllerParams, cmd_vel: bool,
                  robot: Mapping[str, Any] | None = None,
                  cmd_vel_window: float = 0.0) -> PhysicalHold:
    """
    Drive track ``name`` on the physical robot and measure its hold (module text).

    ``params``: the controller (its ``dt`` the robot's period); ``robot``:
    ``physical_robot`` parameters over its defaults (``lockstep``, the input
    mode and the initial pose are set here); ``cmd_vel_window`` [s]: the
    controller's ``cmd_vel_window``.
    """
    from smc_tracker.params import defaults
    traj = track(name)
    r0 = traj.sample(0.0)
    flat = {**defaults('physical_robot'), **(robot or {}), 'lockstep': True,
            'dt': params.dt, 'input_mode': 'velocity' if cmd_vel else 'torque',
            'initial.x': r0.x, 'initial.y': r0.y, 'initial.theta': r0.theta}
    t_end = traj.duration
    run = drive(physical_loop_from_flat(flat), params, traj, t_end + HOLD_FROM + HOLD_FOR,
                cmd_vel=cmd_vel, cmd_vel_window=cmd_vel_window)
    end = traj.sample(t_end + 1e3)
    odo = _measure(run.t, run.odom, end, t_end, params)
    tru = _measure(run.t, run.truth, end, t_end, params)
    return PhysicalHold(name, 'cmd_vel' if cmd_vel else 'torque', *odo, *tru)
