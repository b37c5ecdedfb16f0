"""
Reference trajectories: pose, velocity and acceleration at any time t.

Every trajectory is integrated with the kinematics (2) in closed form or built
from analytic curves, so no numeric differentiation is needed downstream.
``sample(t)`` takes a float and returns a :class:`Reference` of floats. A
trajectory that cannot be built (bad segments, waypoints, a CSV file) raises
:class:`~smc_tracker.errors.TrajectoryError` naming the field. The
identification chirps are :mod:`smc_tracker.core.excite`.
"""

from __future__ import annotations

import bisect
import csv
from dataclasses import dataclass
import math
from pathlib import Path
from typing import NamedTuple, Protocol, Sequence

import numpy as np

from smc_tracker.core.banded import block_tridiagonal
from smc_tracker.errors import TrajectoryError

__all__ = [
    'Reference', 'Trajectory', 'PiecewiseVelocity', 'Circle', 'FigureEight',
    'Waypoints', 'condition1', 'condition2', 'load_waypoints_csv', 'SmoothArcs', 'arrive',
    'parking',
]


class Reference(NamedTuple):
    """Reference state at time t (frozen record)."""

    t: float        # [s]
    x: float        # [m]
    y: float        # [m]
    theta: float    # [rad]
    v: float        # [m/s] v_r
    w: float        # [rad/s] w_r
    a: float        # [m/s^2] dv_r/dt
    alpha: float    # [rad/s^2] dw_r/dt


class Trajectory(Protocol):
    """Anything that gives the reference at time t and has a natural duration."""

    @property
    def duration(self) -> float:
        """Natural duration of the trajectory [s]."""
        ...

    def sample(self, t: float) -> Reference:
        """Return the reference at time ``t`` [s]."""
        ...


def _at_rest(t: float, pose: tuple[float, float, float]) -> Reference:
    """Return the reference standing still at ``pose`` (x [m], y [m], theta [rad])."""
    return Reference(t, pose[0], pose[1], pose[2], 0.0, 0.0, 0.0, 0.0)


def _arc(x0: float, y0: float, th0: float, v: float, w: float,
         tau: float) -> tuple[float, float, float]:
    """Pose after driving (v, w) for tau seconds from (x0, y0, th0): exact (2)."""
    th = th0 + w * tau
    if abs(w * tau) < 1e-9:
        # second-order expansion: exact to rounding for such small turns
        mid = th0 + 0.5 * w * tau
        return x0 + v * tau * math.cos(mid), y0 + v * tau * math.sin(mid), th
    rho = v / w
    return x0 + rho * (math.sin(th) - math.sin(th0)), y0 - rho * (math.cos(th) - math.cos(th0)), th


@dataclass(frozen=True)
class PiecewiseVelocity:
    """
    Reference driven by piecewise-constant (v_r, w_r), integrated with (2).

    ``segments``: ``(t_end [s], v_r [m/s], w_r [rad/s])`` in increasing t_end,
    starting at t = 0. After the last segment the reference stops (v = w = 0)
    at its final pose. Accelerations are zero between the steps (the steps
    themselves are impulses the controller meets as disturbances).
    """

    start: tuple[float, float, float]
    segments: tuple[tuple[float, float, float], ...]

    def __post_init__(self) -> None:
        last = 0.0
        for i, (t_end, v, w) in enumerate(self.segments):
            if not (math.isfinite(t_end) and t_end > last):
                msg = f'segments[{i}].t_end must be finite and > {last}, got {t_end!r}'
                raise TrajectoryError(msg)
            if not (math.isfinite(v) and math.isfinite(w)):
                msg = f'segments[{i}] velocities must be finite, got v={v!r}, w={w!r}'
                raise TrajectoryError(msg)
            last = t_end
        x0, y0, th0 = (float(c) for c in self.start)
        poses: list[tuple[float, float, float]] = [(x0, y0, th0)]
        t0 = 0.0
        for t_end, v, w in self.segments:
            px, py, pth = poses[-1]
            poses.append(_arc(px, py, pth, v, w, t_end - t0))
            t0 = t_end
        object.__setattr__(self, '_poses', tuple(poses))
        object.__setattr__(self, '_ends', tuple(s[0] for s in self.segments))

    @property
    def duration(self) -> float:
        """Time of the last velocity step [s]."""
        return self.segments[-1][0] if self.segments else 0.0

    def sample(self, t: float) -> Reference:
        """Return the reference at ``t`` [s] (t < 0: the start pose at rest)."""
        ends: tuple[float, ...] = self._ends  # type: ignore[attr-defined]
        poses = self._poses  # type: ignore[attr-defined]
        if t < 0.0:
            return _at_rest(t, poses[0])
        i = bisect.bisect_right(ends, t)
        if i >= len(ends):
            return _at_rest(t, poses[-1])
        t0 = ends[i - 1] if i > 0 else 0.0
        _, v, w = self.segments[i]
        px, py, pth = poses[i]
        x, y, th = _arc(px, py, pth, v, w, t - t0)
        return Reference(t, x, y, th, v, w, 0.0, 0.0)


def condition1(start: tuple[float, float, float] = (5.0, 3.0, math.pi / 4),
               duration: float = 10.0) -> PiecewiseVelocity:
    """Condition 1 of section 4: the reference at rest at [5, 3, pi/4]."""
    return PiecewiseVelocity(start, ((duration, 0.0, 0.0),))


def condition2(start: tuple[float, float, float] = (5.0, 3.0, math.pi / 4),
               w2: float = -0.5) -> PiecewiseVelocity:
    """
    Condition 2 of section 4: the 'complicated line'.

    The text's w_r on 3 s <= t < 7.7 s lost a digit ('-0.'); ``w2`` [rad/s]
    defaults to -0.5 (docs/paper.md section 4).
    """
    return PiecewiseVelocity(start, ((3.0, 5.0, 0.0), (7.7, 1.5, w2), (10.0, 3.0, 0.0),
                                     (15.0, 1.5, 0.5), (17.0, 3.0, 0.0)))


def _arc_s(x0: float, y0: float, th0: float, s: float,
           kappa: float) -> tuple[float, float, float]:
    """Pose after a signed arc length s [m] of curvature kappa [1/m] from (x0, y0, th0)."""
    th = th0 + kappa * s
    if abs(kappa * s) < 1e-9:
        mid = th0 + 0.5 * kappa * s
        return x0 + s * math.cos(mid), y0 + s * math.sin(mid), th
    return (x0 + (math.sin(th) - math.sin(th0)) / kappa,
            y0 - (math.cos(th) - math.cos(th0)) / kappa, th)


@dataclass(frozen=True)
class SmoothArcs:
    """
    Arcs driven with smooth speed changes: rests, reversing and stops in closed form.

    ``segments``: ``(duration [s], v_start [m/s], v_end [m/s], curvature [1/m])``.
    In a segment of duration T the speed goes from v0 to v1 as
    v(tau) = v0 + (v1 - v0) (1 - cos(pi tau / T)) / 2, so the acceleration
    a = (v1 - v0) pi / (2 T) sin(pi tau / T) is zero at both ends: speed and
    acceleration are continuous across segments whose speeds meet. The arc
    length is s = v0 tau + (v1 - v0) / 2 (tau - T / pi sin(pi tau / T)),
    the heading theta = theta0 + kappa s, w = kappa v, alpha = kappa a. A
    negative speed drives backwards (the heading is the robot's, v_r < 0);
    v0 = v1 = 0 is a halt. Before 0 and after the last segment the reference
    rests.
    """

    start: tuple[float, float, float]
    segments: tuple[tuple[float, float, float, float], ...]

    def __post_init__(self) -> None:
        x0, y0, th0 = (float(c) for c in self.start)
        poses: list[tuple[float, float, float]] = [(x0, y0, th0)]
        ends: list[float] = []
        t_end = 0.0
        for i, seg in enumerate(self.segments):
            if len(seg) != 4 or not all(math.isfinite(c) for c in seg):
                msg = f'segments[{i}] must be 4 finite numbers (T, v0, v1, kappa), got {seg!r}'
                raise TrajectoryError(msg)
            dur, v0, v1, kappa = seg
            if dur <= 0.0:
                msg = f'segments[{i}] duration must be > 0 [s], got {dur!r}'
                raise TrajectoryError(msg)
            if i and v0 != self.segments[i - 1][2]:
                msg = (f'segments[{i}] starts at v0={v0!r} m/s but segments[{i - 1}] ends at '
                       f'v1={self.segments[i - 1][2]!r} m/s: speed must be continuous')
                raise TrajectoryError(msg)
            s_len = 0.5 * (v0 + v1) * dur
            px, py, pth = poses[-1]
            poses.append(_arc_s(px, py, pth, s_len, kappa))
            t_end += dur
            ends.append(t_end)
        object.__setattr__(self, '_poses', tuple(poses))
        object.__setattr__(self, '_ends', tuple(ends))

    @property
    def duration(self) -> float:
        """End of the last segment [s]."""
        ends: tuple[float, ...] = self._ends  # type: ignore[attr-defined]
        return ends[-1] if ends else 0.0

    def sample(self, t: float) -> Reference:
        """Return the reference at ``t`` [s]."""
        ends: tuple[float, ...] = self._ends  # type: ignore[attr-defined]
        poses = self._poses  # type: ignore[attr-defined]
        if t <= 0.0 or not ends:
            return _at_rest(t, poses[0])
        i = bisect.bisect_right(ends, t)
        if i >= len(ends):
            return _at_rest(t, poses[-1])
        dur, v0, v1, kappa = self.segments[i]
        tau = t - (ends[i - 1] if i else 0.0)
        ph = math.pi * tau / dur
        dv = v1 - v0
        v = v0 + 0.5 * dv * (1.0 - math.cos(ph))
        a = 0.5 * dv * math.pi / dur * math.sin(ph)
        s_len = v0 * tau + 0.5 * dv * (tau - dur / math.pi * math.sin(ph))
        px, py, pth = poses[i]
        x, y, th = _arc_s(px, py, pth, s_len, kappa)
        return Reference(t, x, y, th, v, kappa * v, a, kappa * a)


def arrive(start: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> SmoothArcs:
    """Drive off, run a left arc at 2 m/s and decelerate to rest: 10 s, then rest."""
    return SmoothArcs(start, ((2.0, 0.0, 2.0, 0.0), (4.0, 2.0, 2.0, 0.25),
                              (2.0, 2.0, 0.0, 0.25), (2.0, 0.0, 0.0, 0.0)))


def parking(start: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> SmoothArcs:
    """
    Return a parking manoeuvre: 3 m forward, halt, back a quarter turn into a bay, halt.

    Forward 0 -> 1 -> 0 m/s in 5 s, halt 2 s, backwards 0 -> -0.8 -> 0 m/s on
    an arc of curvature -pi/4 1/m over 2 m (the heading turns +pi/2), halt 3 s.
    """
    k = -math.pi / 4.0
    return SmoothArcs(start, ((2.0, 0.0, 1.0, 0.0), (1.0, 1.0, 1.0, 0.0), (2.0, 1.0, 0.0, 0.0),
                              (2.0, 0.0, 0.0, 0.0), (2.5, 0.0, -0.8, k), (2.5, -0.8, 0.0, k),
                              (3.0, 0.0, 0.0, 0.0)))


@dataclass(frozen=True)
class Circle:
    """Counter-clockwise circle: centre [m], radius [m], speed [m/s], start angle [rad]."""

    radius: float = 2.0
    speed: float = 1.0
    center: tuple[float, float] = (0.0, 0.0)
    phase: float = 0.0
    duration: float = 20.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.radius) and self.radius > 0.0):
            msg = f'circle radius must be > 0 [m], got {self.radius!r}'
            raise TrajectoryError(msg)
        if not math.isfinite(self.speed):
            msg = f'circle speed must be finite [m/s], got {self.speed!r}'
            raise TrajectoryError(msg)

    def sample(self, t: float) -> Reference:
        """Return the reference at ``t`` [s]; it stops at ``duration`` and rests there."""
        om = self.speed / self.radius
        if t > self.duration:
            r = self.sample(self.duration)
            return Reference(t, r.x, r.y, r.theta, 0.0, 0.0, 0.0, 0.0)
        ang = self.phase + om * t
        return Reference(t, self.center[0] + self.radius * math.cos(ang),
                         self.center[1] + self.radius * math.sin(ang),
                         ang + math.pi / 2, self.speed, om, 0.0, 0.0)


def _curve_reference(t: float, d1: tuple[float, float], d2: tuple[float, float],
                     d3: tuple[float, float], pos: tuple[float, float],
                     heading_if_still: float) -> Reference:
    """Unicycle reference of a planar curve from its first three derivatives."""
    x1, y1 = d1
    x2, y2 = d2
    x3, y3 = d3
    v2 = x1 * x1 + y1 * y1
    v = math.sqrt(v2)
    if v < 1e-9:
        return Reference(t, pos[0], pos[1], heading_if_still, 0.0, 0.0, 0.0, 0.0)
    cross = x1 * y2 - y1 * x2
    w = cross / v2
    a = (x1 * x2 + y1 * y2) / v
    # d/dt (cross / v^2) = (x1 y3 - y1 x3) / v^2 - 2 cross (x1 x2 + y1 y2) / v^4
    alpha = (x1 * y3 - y1 * x3) / v2 - 2.0 * cross * (x1 * x2 + y1 * y2) / (v2 * v2)
    return Reference(t, pos[0], pos[1], math.atan2(y1, x1), v, w, a, alpha)


@dataclass(frozen=True)
class FigureEight:
    """
    Lemniscate of Gerono: x = A sin(W t), y = (A/2) sin(2 W t), W = 2 pi / period.

    ``size`` A [m] is the half-width, ``period`` [s] one full eight.
    """

    size: float = 2.0
    period: float = 20.0
    center: tuple[float, float] = (0.0, 0.0)
    duration: float = 20.0

    def __post_init__(self) -> None:
        for name in ('size', 'period'):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0.0):
                msg = f'figure8 {name} must be > 0, got {val!r}'
                raise TrajectoryError(msg)

    def sample(self, t: float) -> Reference:
        """Return the reference at ``t`` [s]; it stops at ``duration`` and rests there."""
        if t > self.duration:
            r = self.sample(self.duration)
            return Reference(t, r.x, r.y, r.theta, 0.0, 0.0, 0.0, 0.0)
        a, om = self.size, 2.0 * math.pi / self.period
        s1, c1 = math.sin(om * t), math.cos(om * t)
        s2, c2 = math.sin(2 * om * t), math.cos(2 * om * t)
        pos = (self.center[0] + a * s1, self.center[1] + 0.5 * a * s2)
        d1 = (a * om * c1, a * om * c2)
        d2 = (-a * om * om * s1, -2.0 * a * om * om * s2)
        d3 = (-a * om ** 3 * c1, -4.0 * a * om ** 3 * c2)
        return _curve_reference(t, d1, d2, d3, pos, 0.0)


def _clamped_spline_second_derivs(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """
    Second derivatives M of the cubic spline through (t, y) with zero end velocities.

    Clamped end conditions y'(t_0) = y'(t_n) = 0: the segment starts from rest
    and comes to rest exactly at its last point (a halt or the end).
    """
    n = len(t)
    h = np.diff(t)
    # the tridiagonal system, row 0 and n-1 the clamped ends (block_tridiagonal: O(n))
    sub, diag, sup, rhs = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    diag[0], sup[0] = 2.0 * h[0], h[0]
    rhs[0] = 6.0 * (y[1] - y[0]) / h[0]
    sub[-1], diag[-1] = h[-1], 2.0 * h[-1]
    rhs[-1] = -6.0 * (y[-1] - y[-2]) / h[-1]
    sub[1:-1], diag[1:-1], sup[1:-1] = h[:-1], 2.0 * (h[:-1] + h[1:]), h[1:]
    dy = np.diff(y) / h
    rhs[1:-1] = 6.0 * (dy[1:] - dy[:-1])
    out: np.ndarray = block_tridiagonal(sub[:, None, None], diag[:, None, None],
                                        sup[:, None, None], rhs[:, None, None])[:, 0, 0]
    return out


@dataclass(frozen=True)
class _Motion:
    """One motion between two rests: a clamped spline over rows i0..i1 of the waypoints."""

    i0: int
    i1: int
    mx: tuple[float, ...]
    my: tuple[float, ...]
    reverse: bool
    th_start: float   # [rad] heading of the robot at the start (limit of the motion)
    th_end: float     # [rad] heading at the end


@dataclass(frozen=True)
class Waypoints:
    """
    Time-stamped waypoints: rests where a position repeats, clamped splines between.

    Consecutive rows with the same position are a halt: the reference stands
    exactly still there (v = w = a = alpha = 0). Between two rests (the
    start, halts, the end) x(t) and y(t) follow a cubic spline with zero
    velocity at both ends, so velocity and acceleration are continuous inside
    a motion and the motion comes to rest exactly. The heading is the tangent
    of the motion; a ``theta`` column that faces against the motion (mean
    cos(theta - tangent) < 0 over the motion's rows) makes it a reversing
    motion: heading = tangent + pi, v_r < 0. At rest the heading is the
    ``theta`` column's value if the file has one, else the heading the
    adjacent motion had as it stopped (or will have as it starts).
    """

    t: tuple[float, ...]
    x: tuple[float, ...]
    y: tuple[float, ...]
    theta: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        n = len(self.t)
        if n < 2:
            msg = f'waypoints need at least 2 rows, got {n}'
            raise TrajectoryError(msg)
        if len(self.x) != n or len(self.y) != n or (
                self.theta is not None and len(self.theta) != n):
            msg = 'waypoints columns t, x, y (and theta) must have the same length'
            raise TrajectoryError(msg)
        for i in range(1, n):
            if not self.t[i] > self.t[i - 1]:
                msg = (f'waypoints t must increase strictly: row {i + 1} has t={self.t[i]!r}'
                       f' after {self.t[i - 1]!r}')
                raise TrajectoryError(msg)
        same = [self.x[i] == self.x[i + 1] and self.y[i] == self.y[i + 1] for i in range(n - 1)]
        motions: list[_Motion] = []
        i = 0
        while i < n - 1:
            if same[i]:
                i += 1
                continue
            j = i
            while j < n - 1 and not same[j]:
                j += 1
            motions.append(self._motion(i, j))
            i = j
        object.__setattr__(self, '_motions', tuple(motions))
        object.__setattr__(self, '_starts', tuple(self.t[m.i0] for m in motions))

    def _motion(self, i0: int, i1: int) -> _Motion:
        tt = np.asarray(self.t[i0:i1 + 1], dtype=float)
        xs = np.asarray(self.x[i0:i1 + 1], dtype=float)
        ys = np.asarray(self.y[i0:i1 + 1], dtype=float)
        mx = _clamped_spline_second_derivs(tt, xs)
        my = _clamped_spline_second_derivs(tt, ys)
        # limit headings: near a clamped end the velocity is parallel to +-M there
        th0 = _direction(mx[0], my[0], xs[1] - xs[0], ys[1] - ys[0])
        th1 = _direction(-mx[-1], -my[-1], xs[-1] - xs[-2], ys[-1] - ys[-2])
        reverse = False
        if self.theta is not None:
            tang = [th0] + [math.atan2(*reversed(self._d1(tt, xs, ys, mx, my, k)))
                            for k in range(1, len(tt) - 1)] + [th1]
            cos_sum = sum(math.cos(self.theta[i0 + k] - a) for k, a in enumerate(tang))
            reverse = cos_sum < 0.0
        flip = math.pi if reverse else 0.0
        return _Motion(i0, i1, tuple(mx), tuple(my), reverse,
                       _wrap(th0 + flip), _wrap(th1 + flip))

    @staticmethod
    def _d1(tt: np.ndarray, xs: np.ndarray, ys: np.ndarray, mx: np.ndarray, my: np.ndarray,
            k: int) -> tuple[float, float]:
        """Velocity of the spline at its knot k (from the right)."""
        h = tt[k + 1] - tt[k]
        return ((xs[k + 1] - xs[k]) / h - h * (2.0 * mx[k] + mx[k + 1]) / 6.0,
                (ys[k + 1] - ys[k]) / h - h * (2.0 * my[k] + my[k + 1]) / 6.0)

    @property
    def duration(self) -> float:
        """Time of the last waypoint [s]."""
        return self.t[-1]

    @property
    def motions(self) -> tuple[tuple[float, float, bool], ...]:
        """(start [s], end [s], reversing) of every motion between rests."""
        ms: tuple[_Motion, ...] = self._motions  # type: ignore[attr-defined]
        return tuple((self.t[m.i0], self.t[m.i1], m.reverse) for m in ms)

    def _rest_heading(self, row: int, motion_before: _Motion | None,
                      motion_after: _Motion | None) -> float:
        if self.theta is not None:
            return self.theta[row]
        if motion_before is not None:
            return motion_before.th_end
        if motion_after is not None:
            return motion_after.th_start
        return 0.0

    def sample(self, t: float) -> Reference:
        """Return the reference at ``t`` [s]."""
        ms: tuple[_Motion, ...] = self._motions  # type: ignore[attr-defined]
        starts: tuple[float, ...] = self._starts  # type: ignore[attr-defined]
        k = bisect.bisect_right(starts, t) - 1   # the last motion that started at or before t
        before: _Motion | None = None
        after: _Motion | None = ms[0] if ms else None
        if k >= 0:
            m = ms[k]
            if self.t[m.i0] < t < self.t[m.i1]:
                return self._sample_motion(m, t)
            if t <= self.t[m.i0]:   # exactly at its start: still at rest before it
                before, after = (ms[k - 1] if k > 0 else None), m
            else:
                before, after = m, (ms[k + 1] if k + 1 < len(ms) else None)
        # at rest: before the first motion, in a halt, or after the last motion
        row = before.i1 if before is not None else (after.i0 if after is not None else 0)
        th = self._rest_heading(row, before, after)
        return Reference(t, self.x[row], self.y[row], th, 0.0, 0.0, 0.0, 0.0)

    def _sample_motion(self, m: _Motion, t: float) -> Reference:
        i = min(bisect.bisect_right(self.t, t) - 1, m.i1 - 1)
        h = self.t[i + 1] - self.t[i]
        u = t - self.t[i]
        k = i - m.i0
        out: list[tuple[float, float, float, float]] = []
        for ys, ms in ((self.x, m.mx), (self.y, m.my)):
            y0, y1, m0, m1 = ys[i], ys[i + 1], ms[k], ms[k + 1]
            c = (y1 - y0) / h - h * (2.0 * m0 + m1) / 6.0
            out.append((y0 + c * u + 0.5 * m0 * u * u + (m1 - m0) * u ** 3 / (6.0 * h),
                        c + m0 * u + 0.5 * (m1 - m0) * u * u / h,
                        m0 + (m1 - m0) * u / h,
                        (m1 - m0) / h))
        (px, vx, ax, jx), (py, vy, ay, jy) = out
        pos, d1, d2, d3 = (px, py), (vx, vy), (ax, ay), (jx, jy)
        still = m.th_end if t - self.t[m.i0] > self.t[m.i1] - t else m.th_start
        r = _curve_reference(t, d1, d2, d3, pos, still)
        if not m.reverse or r.v == 0.0:
            return r
        return Reference(t, r.x, r.y, _wrap(r.theta + math.pi), -r.v, r.w, -r.a, r.alpha)


def _wrap(a: float) -> float:
    """Wrap an angle [rad] to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _direction(dx: float, dy: float, cx: float, cy: float) -> float:
    """Heading of (dx, dy), or of the chord (cx, cy) where (dx, dy) vanishes."""
    if math.hypot(dx, dy) > 1e-12:
        return math.atan2(dy, dx)
    return math.atan2(cy, cx)


def load_waypoints_csv(path: str | Path) -> Waypoints:
    """
    Read a waypoint CSV with header ``t,x,y`` and optional ``theta``.

    Errors name the file, the row and the column.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        msg = f'waypoints file {str(path)!r} cannot be read: {exc.strerror}'
        raise TrajectoryError(msg) from exc
    rows = list(csv.reader(text.splitlines()))
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if not rows:
        msg = f'waypoints file {str(path)!r} is empty'
        raise TrajectoryError(msg)
    header = [c.strip().lower() for c in rows[0]]
    for need in ('t', 'x', 'y'):
        if need not in header:
            msg = (f'waypoints file {str(path)!r}: header {rows[0]!r} lacks column {need!r}'
                   ' (need t,x,y[,theta])')
            raise TrajectoryError(msg)
    cols: dict[str, list[float]] = {k: [] for k in header}
    for lineno, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            msg = (f'waypoints file {str(path)!r} row {lineno}: {len(row)} fields,'
                   f' header has {len(header)}')
            raise TrajectoryError(msg)
        for name, cell in zip(header, row):
            try:
                val = float(cell)
            except ValueError:
                msg = (f'waypoints file {str(path)!r} row {lineno} column {name!r}:'
                       f' {cell!r} is not a number')
                raise TrajectoryError(msg) from None
            if not math.isfinite(val):
                msg = (f'waypoints file {str(path)!r} row {lineno} column {name!r}:'
                       f' {cell!r} is not finite')
                raise TrajectoryError(msg)
            cols[name].append(val)
        if len(cols['t']) > 1 and not cols['t'][-1] > cols['t'][-2]:
            msg = (f'waypoints file {str(path)!r} row {lineno}: t={cols["t"][-1]!r} must be'
                   f' greater than the previous row\'s t={cols["t"][-2]!r} (t must increase)')
            raise TrajectoryError(msg)
    theta: Sequence[float] | None = cols.get('theta')
    try:
        return Waypoints(tuple(cols['t']), tuple(cols['x']), tuple(cols['y']),
                         tuple(theta) if theta is not None else None)
    except TrajectoryError as exc:
        msg = f'waypoints file {str(path)!r}: {exc}'
        raise TrajectoryError(msg) from None
