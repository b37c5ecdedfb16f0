"""
A trajectory given as time-stamped points (pose, velocity, acceleration), sampled at any t.

This is what the controller receives as a whole timed trajectory (one
``MultiDOFJointTrajectory``) and what :mod:`smc_tracker.core.path_timing`
makes of a planner's path. :meth:`SampledTrajectory.sample` interpolates
between two neighbouring points, choosing per interval (decided once, when
the trajectory is built):

``arc``
    the left point's constant (v, w), integrated with the unicycle
    kinematics (2), lands on the right point (within 1e-9 m / 1e-9 rad) and
    the left point has zero accelerations: the interval is that arc, exactly.
    This makes the interpolation exact for every reference made of
    piecewise-constant velocities (Condition 1 and 2, the circle), velocity
    steps included, as long as the steps are points of the trajectory
    (:func:`from_reference` adds them).
``turn``
    both points at rest at the same position: the position stays, the
    heading is the quintic Hermite of (theta, w, alpha) at both ends.
``hermite``
    otherwise the position is the quintic Hermite interpolant of the two
    points' position, world-frame velocity and world-frame acceleration,
    and the unicycle state is derived from it (heading = direction of the
    velocity, turned by pi when the points drive backwards; v, w, a, alpha
    from the first three derivatives). It reproduces any polynomial curve of
    degree <= 5 exactly, so a cubic-spline waypoint track whose knots are
    points is exact; a smooth curve (the figure eight) is matched to O(h^6).

Before the first point the reference is the first pose at rest; after the
last, the last pose at rest (the robot is to stop and hold there).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass
import math
from typing import Any, Iterable, Sequence

from smc_tracker.core.references import Reference
from smc_tracker.errors import TrajectoryError

__all__ = ['SampledTrajectory', 'from_reference', 'reference_knots', 'ARC_TOL', 'REST_SPEED',
           # smc_tracker.errors' class, raised here; named here too for the modules of ros/
           # that import it from this one
           'TrajectoryError']

ARC_TOL = 1e-9      # [m, rad] an arc must land this close on the next point
REST_SPEED = 1e-9   # [m/s] |v| below this is at rest
_JUMP = 1e-6        # [s] width of the interval that carries a velocity jump at a knot


def _wrap(a: float) -> float:
    """Wrap an angle [rad] into [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _arc(x: float, y: float, th: float, v: float, w: float,
         tau: float) -> tuple[float, float, float]:
    """Pose after (v [m/s], w [rad/s]) for ``tau`` [s] from (x, y, th): exact unicycle (2)."""
    dth = w * tau
    if abs(dth) < 1e-9:
        mid = th + 0.5 * dth
        return x + v * tau * math.cos(mid), y + v * tau * math.sin(mid), th + dth
    rho = v / w
    return (x + rho * (math.sin(th + dth) - math.sin(th)),
            y - rho * (math.cos(th + dth) - math.cos(th)), th + dth)


def _hermite5(p0: float, v0: float, a0: float, p1: float, v1: float, a1: float, h: float,
              tau: float) -> tuple[float, float, float, float]:
    """Quintic Hermite on [0, h] at ``tau``: value and first three derivatives."""
    s = tau / h
    # coefficients in s of the polynomial with the end conditions scaled by h
    c0, c1, c2 = p0, v0 * h, 0.5 * a0 * h * h
    dp = p1 - p0 - c1 - c2
    dv = v1 * h - c1 - 2.0 * c2
    da = a1 * h * h - 2.0 * c2
    c3 = 10.0 * dp - 4.0 * dv + 0.5 * da
    c4 = -15.0 * dp + 7.0 * dv - da
    c5 = 6.0 * dp - 3.0 * dv + 0.5 * da
    p = c0 + s * (c1 + s * (c2 + s * (c3 + s * (c4 + s * c5))))
    d1 = c1 + s * (2.0 * c2 + s * (3.0 * c3 + s * (4.0 * c4 + s * 5.0 * c5)))
    d2 = 2.0 * c2 + s * (6.0 * c3 + s * (12.0 * c4 + s * 20.0 * c5))
    d3 = 6.0 * c3 + s * (24.0 * c4 + s * 60.0 * c5)
    return p, d1 / h, d2 / (h * h), d3 / (h * h * h)


def _world_derivs(r: Reference) -> tuple[float, float, float, float]:
    """World-frame velocity and acceleration (xd, yd, xdd, ydd) of a unicycle reference."""
    c, s = math.cos(r.theta), math.sin(r.theta)
    return (r.v * c, r.v * s, r.a * c - r.v * r.w * s, r.a * s + r.v * r.w * c)


@dataclass(frozen=True)
class SampledTrajectory:
    """
    Points (``Reference``, ``t`` = time from the start [s]) with strictly increasing t.

    Build with :meth:`from_points` (validates, names the bad point) or
    :func:`from_reference` (sample one of the package's references).
    """

    points: tuple[Reference, ...]

    def __post_init__(self) -> None:
        pts = self.points
        kinds: list[str] = []
        for i in range(len(pts) - 1):
            kinds.append(self._classify(pts[i], pts[i + 1]))
        object.__setattr__(self, '_kinds', tuple(kinds))
        object.__setattr__(self, '_times', tuple(p.t for p in pts))

    @classmethod
    def from_points(cls, points: Iterable[Reference], max_points: int = 0,
                    what: str = 'trajectory') -> SampledTrajectory:
        """Validate and build; ``max_points`` (0 = no limit) bounds the number of points."""
        pts = tuple(points)
        if not pts:
            msg = f'{what} is empty: no points'
            raise TrajectoryError(msg)
        if max_points > 0 and len(pts) > max_points:
            msg = (f'{what} has {len(pts)} points, more than max_trajectory_points = '
                   f'{max_points}')
            raise TrajectoryError(msg)
        for i, p in enumerate(pts):
            for name, val in zip(Reference._fields, p):
                if not math.isfinite(val):
                    msg = f'{what} points[{i}].{name} = {val!r} is not finite'
                    raise TrajectoryError(msg)
            if p.t < 0.0:
                msg = f'{what} points[{i}].time_from_start = {p.t!r} s is negative'
                raise TrajectoryError(msg)
            if i > 0 and not p.t > pts[i - 1].t:
                msg = (f'{what} points[{i}].time_from_start = {p.t!r} s is not after '
                       f'points[{i - 1}].time_from_start = {pts[i - 1].t!r} s (must increase)')
                raise TrajectoryError(msg)
        return cls(pts)

    @property
    def duration(self) -> float:
        """Time from the start of the last point [s]."""
        return self.points[-1].t

    @property
    def kinds(self) -> tuple[str, ...]:
        """Interpolation of each interval: 'arc', 'turn' or 'hermite'."""
        return self._kinds  # type: ignore[attr-defined,no-any-return]

    @staticmethod
    def _classify(p: Reference, q: Reference) -> str:
        h = q.t - p.t
        if p.a == 0.0 and p.alpha == 0.0:
            x, y, th = _arc(p.x, p.y, p.theta, p.v, p.w, h)
            if (math.hypot(x - q.x, y - q.y) <= ARC_TOL
                    and abs(_wrap(th - q.theta)) <= ARC_TOL):
                return 'arc'
        if (abs(p.v) < REST_SPEED and abs(q.v) < REST_SPEED and p.a == 0.0 and q.a == 0.0
                and math.hypot(q.x - p.x, q.y - p.y) <= ARC_TOL):
            return 'turn'
        return 'hermite'

    def sample(self, t: float) -> Reference:
        """Return the reference at ``t`` [s] (time from the start)."""
        pts = self.points
        if t <= pts[0].t:
            if t == pts[0].t:
                return pts[0]
            p = pts[0]
            return Reference(t, p.x, p.y, p.theta, 0.0, 0.0, 0.0, 0.0)
        if t >= pts[-1].t:
            p = pts[-1]
            return Reference(t, p.x, p.y, p.theta, 0.0, 0.0, 0.0, 0.0)
        times: tuple[float, ...] = self._times  # type: ignore[attr-defined]
        i = bisect.bisect_right(times, t) - 1
        p, q = pts[i], pts[i + 1]
        tau = t - p.t
        if tau == 0.0:
            return p
        return interpolate(p, q, t, self.kinds[i])


def interpolate(p: Reference, q: Reference, t: float, kind: str | None = None) -> Reference:
    """Return the reference at ``t`` [s] between the points ``p`` and ``q`` (``kind``)."""
    if kind is None:
        kind = SampledTrajectory._classify(p, q)
    h = q.t - p.t
    tau = t - p.t
    if kind == 'arc':
        x, y, th = _arc(p.x, p.y, p.theta, p.v, p.w, tau)
        return Reference(t, x, y, th, p.v, p.w, 0.0, 0.0)
    if kind == 'turn':
        th, w, al, _ = _hermite5(p.theta, p.w, p.alpha, p.theta + _wrap(q.theta - p.theta),
                                 q.w, q.alpha, h, tau)
        return Reference(t, p.x, p.y, th, 0.0, w, 0.0, al)
    dp, dq = _world_derivs(p), _world_derivs(q)
    x, x1, x2, x3 = _hermite5(p.x, dp[0], dp[2], q.x, dq[0], dq[2], h, tau)
    y, y1, y2, y3 = _hermite5(p.y, dp[1], dp[3], q.y, dq[1], dq[3], h, tau)
    sign = 1.0 if (p.v > REST_SPEED or (abs(p.v) <= REST_SPEED and q.v >= 0.0)) else -1.0
    v2 = x1 * x1 + y1 * y1
    speed = math.sqrt(v2)
    if speed < 1e-9:
        frac = tau / h
        th = p.theta + frac * _wrap(q.theta - p.theta)
        a = sign * (x2 * math.cos(th) + y2 * math.sin(th))
        return Reference(t, x, y, th, 0.0, 0.0, a, 0.0)
    tangent = math.atan2(y1, x1) + (0.0 if sign > 0.0 else math.pi)
    th = p.theta + _wrap(tangent - p.theta)
    cross = x1 * y2 - y1 * x2
    dot = x1 * x2 + y1 * y2
    w = cross / v2
    a = sign * dot / speed
    alpha = (x1 * y3 - y1 * x3) / v2 - 2.0 * cross * dot / (v2 * v2)
    return Reference(t, x, y, th, sign * speed, w, a, alpha)


def reference_knots(traj: Any) -> tuple[float, ...]:
    """Return the times [s] where a reference changes piece (velocity steps, knots)."""
    knots = getattr(traj, 'knots', None)
    if knots is not None:
        return tuple(float(k) for k in knots)
    segments = getattr(traj, 'segments', None)
    if segments is not None:          # PiecewiseVelocity: the velocity steps
        return tuple(float(s[0]) for s in segments)
    ts = getattr(traj, 't', None)
    if isinstance(ts, (tuple, list)):  # Waypoints: the spline knots
        return tuple(float(v) for v in ts)
    return ()


def from_reference(traj: Any, duration: float, resolution: float,
                   knots: Sequence[float] | None = None) -> SampledTrajectory:
    """
    Sample a reference (anything with ``sample(t)``) into points on [0, ``duration``] [s].

    Points every ``resolution`` [s], plus the reference's knots
    (:func:`reference_knots`), its own end (``traj.duration``, where a
    reference stopping at speed jumps to rest) and the end, so piecewise
    references are exact.
    """
    if not (duration > 0.0 and resolution > 0.0):
        msg = f'duration ({duration!r} s) and resolution ({resolution!r} s) must be > 0'
        raise TrajectoryError(msg)
    n = int(math.floor(duration / resolution + 1e-9))
    times = {round(k * resolution, 12) for k in range(n + 1)}
    times.add(float(duration))
    ks = list(reference_knots(traj) if knots is None else knots)
    end = getattr(traj, 'duration', None)
    if knots is None and isinstance(end, (int, float)) and 0.0 < end < duration:
        ks.append(float(end))   # the reference's own end: it stops there (v may jump to 0)
    for k in ks:
        if 0.0 <= k <= duration:
            times.add(float(k))
            # a jump of the velocities at a knot (a waypoint track leaving rest): one more
            # point either side, so the jump sits in an interval of _JUMP [s]
            at = traj.sample(k)
            for side in (-_JUMP, _JUMP):
                if 0.0 <= k + side <= duration:
                    near = traj.sample(k + side)
                    if abs(near.v - at.v) + abs(near.w - at.w) > 1e-3:
                        times.add(float(k + side))
    ordered = sorted(times)
    # merge times closer than 1 us (rounding), keeping the knot
    kept: list[float] = []
    for t in ordered:
        if kept and t - kept[-1] < 0.5 * _JUMP:
            continue
        kept.append(t)
    return SampledTrajectory.from_points(traj.sample(t)._replace(t=t) for t in kept)
