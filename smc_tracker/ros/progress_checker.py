"""
Progress checking while tracking (no rclpy here), after Nav2's SimpleProgressChecker.

While a trajectory is being tracked (before its end), the robot must move
``radius`` [m] away from where it was ``time`` [s] before, in the time of the
odometry stamps: each time it leaves the circle of ``radius`` around the
last baseline pose, the baseline moves to the robot (and the time starts
again). A robot that stays inside the circle for longer than ``time`` while
its reference moved more than ``radius`` since the baseline makes no
progress (a reference resting or turning on the spot asks for none, unlike
Nav2's checker, which knows no reference): :meth:`ProgressChecker.update`
returns True from that step on
(the node then commands a stop, reports ``no progress`` and logs it once)
until :meth:`ProgressChecker.reset` (a new trajectory or plan). After the
trajectory's end the robot rests by design: no check. ``time`` 0 disables it.
"""

from __future__ import annotations

import math

from smc_tracker.errors import ParameterError

__all__ = ['ProgressChecker']


class ProgressChecker:
    """Has the robot moved ``radius`` [m] within ``time`` [s] of stamp time."""

    def __init__(self, radius: float = 0.5, time: float = 10.0) -> None:
        """``radius`` [m] > 0; ``time`` [s] >= 0 (0: never report)."""
        if not (math.isfinite(radius) and radius > 0.0):
            msg = f'progress radius must be a finite number > 0 m, got {radius!r}'
            raise ParameterError(msg, 'progress.radius')
        if not (math.isfinite(time) and time >= 0.0):
            msg = f'progress time must be a finite number >= 0 s, got {time!r}'
            raise ParameterError(msg, 'progress.time')
        self.radius = radius
        self.time = time
        # (t [s], x [m], y [m], x_r [m], y_r [m]): robot and reference at the baseline
        self.baseline: tuple[float, float, float, float, float] | None = None
        self.failed = False

    def reset(self) -> None:
        """Start over: a new trajectory."""
        self.baseline = None
        self.failed = False

    def update(self, t: float, x: float, y: float, xr: float, yr: float,
               tracking: bool) -> bool:
        """
        Take the robot at (``x``, ``y``) [m] at stamp time ``t`` [s]; True: no progress.

        (``xr``, ``yr``) [m]: the reference position at ``t``. ``tracking``:
        the reference at ``t`` is before its end (after it, and before the
        start, the baseline restarts).
        """
        if self.failed:
            return True
        if not tracking or self.time <= 0.0:
            self.baseline = None
            return False
        b = self.baseline
        if b is None or math.hypot(x - b[1], y - b[2]) > self.radius or t < b[0]:
            self.baseline = (t, x, y, xr, yr)
            return False
        if t - b[0] > self.time and math.hypot(xr - b[3], yr - b[4]) > self.radius:
            self.failed = True
        return self.failed

    def stalled_for(self, t: float) -> float:
        """Return how long [s] at ``t`` the robot has stayed within the radius (0: no baseline)."""
        return 0.0 if self.baseline is None else max(0.0, t - self.baseline[0])
