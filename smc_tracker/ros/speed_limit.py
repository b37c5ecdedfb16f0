"""
A live speed limit on a timed trajectory: re-timing, not clipping (no rclpy here).

A limit ``v_lim`` [m/s] (the ``speed_limit`` topic or parameter; <= 0: none)
slows the trajectory in force from the current point on: its time runs at a
scale ``s = min(1, v_lim / v_peak)``, ``v_peak`` the largest ``|v|`` of its
points from there to the end. The path is kept; the reference at clock time
``t`` (from the trajectory's start) is the trajectory's at

    tau(t) = tau_k + s_k (t - t_k)   for t >= t_k     (t_k: the k-th change)

with the velocities scaled by ``s_k`` and the accelerations by ``s_k^2``, so
the reference speed stays within the limit and the end comes later, at
``t_k + (duration - tau_k) / s_k``. The node also keeps the cmd_vel command
within the limit (the robot is slowed at once, not after the controller's
transient). A new trajectory starts at scale 1 (the limit then applies to it).
"""

from __future__ import annotations

import bisect
from typing import Any, Sequence

from smc_tracker.core.references import Reference

__all__ = ['TimeWarp', 'limit_scale', 'peak_speed']


def peak_speed(times: Sequence[float], speeds: Sequence[float], tau: float) -> float:
    """Return the largest |v| [m/s] of the points at or after ``tau`` (and the one before)."""
    i = max(0, bisect.bisect_right(times, tau) - 1)
    return max((abs(v) for v in speeds[i:]), default=0.0)


def limit_scale(limit: float, points: Sequence[Any], warp: 'TimeWarp',
                t: float) -> tuple[float, float]:
    """
    Return (scale, peak |v| [m/s]) of a trajectory's ``points`` from clock time ``t`` [s] on.

    The scale is ``min(1, limit / peak)`` (1 without a limit: ``limit`` <= 0),
    the peak taken from the trajectory time ``warp`` maps ``t`` to.
    """
    tau = warp.tau(t)[0]
    peak = peak_speed([p.t for p in points], [p.v for p in points], tau)
    return (1.0 if limit <= 0.0 or peak <= limit else limit / peak), peak


class TimeWarp:
    """Piecewise-linear map from clock time to trajectory time, with its scale."""

    def __init__(self) -> None:
        """Start at scale 1: trajectory time = clock time."""
        self.segments: list[tuple[float, float, float]] = [(0.0, 0.0, 1.0)]   # (t, tau, s)

    @property
    def scale(self) -> float:
        """Return the scale in force after the last change."""
        return self.segments[-1][2]

    def tau(self, t: float) -> tuple[float, float]:
        """Return (trajectory time [s], scale) at clock time ``t`` [s] from the start."""
        k = len(self.segments) - 1
        while k > 0 and self.segments[k][0] > t:
            k -= 1
        t0, tau0, s = self.segments[k]
        return tau0 + s * (t - t0), s

    def set_scale(self, t: float, scale: float) -> None:
        """From clock time ``t`` [s] on, run the trajectory at ``scale`` (0 < scale <= 1)."""
        if not 0.0 < scale <= 1.0:
            msg = f'scale must be in (0, 1], got {scale!r}'
            raise ValueError(msg)  # programming error: limit_scale computes the scale
        if abs(scale - self.scale) <= 1e-12:
            return
        tau, _s = self.tau(t)
        self.segments = [seg for seg in self.segments if seg[0] < t] or [(0.0, 0.0, 1.0)]
        self.segments.append((t, tau, scale))

    def sample(self, ref_at: Reference, s: float) -> Reference:
        """Return the reference ``ref_at`` (sampled at tau) with its rates scaled by ``s``."""
        if s == 1.0:
            return ref_at
        return ref_at._replace(v=ref_at.v * s, w=ref_at.w * s, a=ref_at.a * s * s,
                               alpha=ref_at.alpha * s * s)
