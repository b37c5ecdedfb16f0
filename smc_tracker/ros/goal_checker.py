"""
Goal checking at the end of a trajectory (no rclpy here), after Nav2's goal checkers.

Once the reference has ended (its last pose, at rest), the goal is reached
when the robot is within ``xy_tolerance`` [m] of that pose, within
``yaw_tolerance`` [rad] of its heading, and stopped: ``|v| <= stopped_v``
[m/s] and ``|w| <= stopped_w`` [rad/s] (Nav2's SimpleGoalChecker with the
StoppedGoalChecker's velocity test; its defaults 0.25 m, 0.25 rad, 0.25 m/s,
0.25 rad/s). ``stateful``: once the position was within the tolerance, only
the heading and the velocities are checked afterwards (a robot turning on the
spot to the final heading may drift out of the position tolerance).

The checker reports the goal once per trajectory (:meth:`GoalChecker.update`
returns True at that step only); :meth:`GoalChecker.reset` starts over (a new
trajectory or plan). Reaching the goal changes no command: the hold at rest
goes on (``hold_radius`` / ``hold_heading``: inside that band the robot is
held with the hold law's small gains, in cmd_vel mode commanded its velocity
targets; ``at_end: stop`` stops publishing instead).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from smc_tracker.errors import ParameterError

__all__ = ['GoalTolerances', 'GoalChecker']


@dataclass(frozen=True)
class GoalTolerances:
    """When the goal counts as reached (the ``goal.*`` parameters)."""

    xy_tolerance: float = 0.25     # [m] distance to the final pose
    yaw_tolerance: float = 0.25    # [rad] heading error to the final heading
    stateful: bool = True          # position latched once within xy_tolerance
    stopped_v: float = 0.25        # [m/s] |v| at most this
    stopped_w: float = 0.25        # [rad/s] |w| at most this

    def __post_init__(self) -> None:
        """Check every bound is positive and finite."""
        for name in ('xy_tolerance', 'yaw_tolerance', 'stopped_v', 'stopped_w'):
            val = getattr(self, name)
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0.0):
                msg = f'goal {name} must be a finite number > 0, got {val!r}'
                raise ParameterError(msg, f'goal.{name}')


def _wrap(a: float) -> float:
    """Angle [rad] wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class GoalChecker:
    """Stateful goal test of one trajectory at a time."""

    def __init__(self, tol: GoalTolerances) -> None:
        """Start with the goal not reached."""
        self.tol = tol
        self.reached = False
        self.xy_latched = False

    def reset(self) -> None:
        """Start over: a new trajectory (the goal is not reached)."""
        self.reached = False
        self.xy_latched = False

    def update(self, ended: bool, distance: float, heading_error: float, v: float,
               w: float) -> bool:
        """
        Take one control step; return True at the step the goal is reached (once).

        ``ended``: the reference at this step is past the trajectory's end;
        ``distance`` [m] and ``heading_error`` [rad] from the robot to the
        reference pose; ``v`` [m/s], ``w`` [rad/s] the measured velocities.
        Before the end nothing counts (the latch neither).
        """
        if self.reached or not ended:
            return False
        tol = self.tol
        if not (self.xy_latched or distance <= tol.xy_tolerance):
            return False
        if tol.stateful:
            self.xy_latched = True
        if abs(_wrap(heading_error)) > tol.yaw_tolerance:
            return False
        if abs(v) > tol.stopped_v or abs(w) > tol.stopped_w:
            return False
        self.reached = True
        return True
