"""
Tracking feedback (no rclpy here): the errors in the reference frame and what is left.

For the robot at (x, y, theta) and the reference pose (x_r, y_r, theta_r) of the
same stamp, with e = (x - x_r, y - y_r):

- along-track error  e . (cos theta_r, sin theta_r)   [m], > 0: the robot is ahead;
- cross-track error  e . (-sin theta_r, cos theta_r)  [m], > 0: the robot is left of it;
- heading error      wrap(theta - theta_r)            [rad], in [-pi, pi).

The remaining distance [m] is the length of the trajectory from the reference point
on, along its points (chords between consecutive points, the last partial one from
the reference position); the remaining time [s] is its duration less the
reference time. ``controller_state`` carries all five (fields ``cross_track``,
``along_track``, ``heading_error``, ``remaining_distance``, ``remaining_time``).
"""

from __future__ import annotations

import bisect
import math
from typing import NamedTuple, Sequence

__all__ = ['Feedback', 'frame_errors', 'Remaining']


class Feedback(NamedTuple):
    """One step's tracking feedback."""

    cross_track: float         # [m] signed, > 0 left of the reference
    along_track: float         # [m] signed, > 0 ahead of the reference
    heading_error: float       # [rad] theta - theta_r, wrapped
    remaining_distance: float  # [m]
    remaining_time: float      # [s] at the time scale in force
    time_scale: float = 1.0    # the speed limit's re-timing (ros/speed_limit.py)


def frame_errors(x: float, y: float, theta: float, xr: float, yr: float,
                 thr: float) -> tuple[float, float, float]:
    """Return (cross-track [m], along-track [m], heading error [rad]) in the reference frame."""
    dx, dy = x - xr, y - yr
    c, s = math.cos(thr), math.sin(thr)
    heading = (theta - thr + math.pi) % (2.0 * math.pi) - math.pi
    return -s * dx + c * dy, c * dx + s * dy, heading


class Remaining:
    """Distance and time left on one trajectory (its points' times and positions)."""

    def __init__(self, times: Sequence[float], xs: Sequence[float],
                 ys: Sequence[float]) -> None:
        """Take the trajectory's points: ``times`` [s] increasing, ``xs``, ``ys`` [m]."""
        if not (len(times) == len(xs) == len(ys) and len(times) >= 1):
            msg = (f'times, xs, ys must have one equal length >= 1, got {len(times)}, '
                   f'{len(xs)}, {len(ys)}')
            raise ValueError(msg)  # programming error: the node passes one trajectory's points
        self.times = list(times)
        self.xs, self.ys = list(xs), list(ys)
        # tail[i]: the length from point i to the end, along the chords
        tail = [0.0] * len(times)
        for i in range(len(times) - 2, -1, -1):
            tail[i] = tail[i + 1] + math.hypot(xs[i + 1] - xs[i], ys[i + 1] - ys[i])
        self.tail = tail
        self.duration = self.times[-1]

    def at(self, t: float, xr: float, yr: float) -> tuple[float, float]:
        """Return (remaining distance [m], remaining time [s]) at reference time ``t``."""
        if t >= self.duration:
            return 0.0, 0.0
        i = bisect.bisect_right(self.times, t)   # the next point after t
        if i == 0:
            return self.tail[0], self.duration - t
        return (self.tail[i] + math.hypot(self.xs[i] - xr, self.ys[i] - yr),
                self.duration - t)
