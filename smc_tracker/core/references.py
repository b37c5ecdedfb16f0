"""
Reference trajectories: pose, velocity and acceleration at any time t.

Every trajectory is integrated with the kinematics (2) in closed form or built
from analytic curves, so no numeric differentiation is needed downstream.
``sample(t)`` takes a float and returns a :class:`Reference` of floats.
"""

from __future__ import annotations

import bisect
import csv
from dataclasses import dataclass
import math
from pathlib import Path
from typing import NamedTuple, Protocol, Sequence

import numpy as np

__all__ = [
    'Reference', 'Trajectory', 'PiecewiseVelocity', 'Circle', 'FigureEight',
    'Waypoints', 'condition1', 'condition2', 'load_waypoints_csv',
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
                raise ValueError(msg)
            if not (math.isfinite(v) and math.isfinite(w)):
                msg = f'segments[{i}] velocities must be finite, got v={v!r}, w={w!r}'
                raise ValueError(msg)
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
            x, y, th = poses[0]
            return Reference(t, x, y, th, 0.0, 0.0, 0.0, 0.0)
        i = bisect.bisect_right(ends, t)
        if i >= len(ends):
            x, y, th = poses[-1]
            return Reference(t, x, y, th, 0.0, 0.0, 0.0, 0.0)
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
    defaults to -0.5 (PAPER-NOTES section 1).
    """
    return PiecewiseVelocity(start, ((3.0, 5.0, 0.0), (7.7, 1.5, w2), (10.0, 3.0, 0.0),
                                     (15.0, 1.5, 0.5), (17.0, 3.0, 0.0)))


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
            raise ValueError(msg)
        if not math.isfinite(self.speed):
            msg = f'circle speed must be finite [m/s], got {self.speed!r}'
            raise ValueError(msg)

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
                raise ValueError(msg)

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


def _natural_spline_second_derivs(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Second derivatives of the natural cubic spline through (t, y)."""
    n = len(t)
    m = np.zeros(n)
    if n < 3:
        return m
    h = np.diff(t)
    a = np.zeros((n - 2, n - 2))
    rhs = 6.0 * (np.diff(y[1:]) / h[1:] - np.diff(y[:-1]) / h[:-1])
    for i in range(n - 2):
        a[i, i] = 2.0 * (h[i] + h[i + 1])
        if i > 0:
            a[i, i - 1] = h[i]
        if i < n - 3:
            a[i, i + 1] = h[i + 1]
    m[1:-1] = np.linalg.solve(a, rhs)
    return m


@dataclass(frozen=True)
class Waypoints:
    """
    Time-stamped waypoints joined by a natural cubic spline in x(t) and y(t).

    The heading is the tangent of the curve; where the curve is at rest (and
    before the first / after the last waypoint) it is the ``theta`` column if
    the file has one, else the nearest tangent. The spline has continuous
    velocity and acceleration; its third derivative is piecewise constant.
    """

    t: tuple[float, ...]
    x: tuple[float, ...]
    y: tuple[float, ...]
    theta: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        n = len(self.t)
        if n < 2:
            msg = f'waypoints need at least 2 rows, got {n}'
            raise ValueError(msg)
        if len(self.x) != n or len(self.y) != n or (
                self.theta is not None and len(self.theta) != n):
            msg = 'waypoints columns t, x, y (and theta) must have the same length'
            raise ValueError(msg)
        for i in range(1, n):
            if not self.t[i] > self.t[i - 1]:
                msg = (f'waypoints t must increase strictly: row {i + 1} has t={self.t[i]!r}'
                       f' after {self.t[i - 1]!r}')
                raise ValueError(msg)
        tt = np.asarray(self.t, dtype=float)
        mx = _natural_spline_second_derivs(tt, np.asarray(self.x, dtype=float))
        my = _natural_spline_second_derivs(tt, np.asarray(self.y, dtype=float))
        object.__setattr__(self, '_mx', tuple(mx))
        object.__setattr__(self, '_my', tuple(my))
        th_end = self.theta[-1] if self.theta is not None else self._tangent_at(n - 2, 1.0)
        th_start = self.theta[0] if self.theta is not None else self._tangent_at(0, 0.0)
        object.__setattr__(self, '_th_end', th_end)
        object.__setattr__(self, '_th_start', th_start)

    @property
    def duration(self) -> float:
        """Time of the last waypoint [s]."""
        return self.t[-1]

    def _eval(self, i: int, u: float) -> tuple[tuple[float, float], ...]:
        """Position and three derivatives on interval i at offset u [s]."""
        h = self.t[i + 1] - self.t[i]
        out = []
        for ys, ms in ((self.x, self._mx), (self.y, self._my)):  # type: ignore[attr-defined]
            y0, y1, m0, m1 = ys[i], ys[i + 1], ms[i], ms[i + 1]
            c = (y1 - y0) / h - h * (2.0 * m0 + m1) / 6.0
            p = y0 + c * u + 0.5 * m0 * u * u + (m1 - m0) * u ** 3 / (6.0 * h)
            d1 = c + m0 * u + 0.5 * (m1 - m0) * u * u / h
            d2 = m0 + (m1 - m0) * u / h
            d3 = (m1 - m0) / h
            out.append((p, d1, d2, d3))
        return tuple((out[0][k], out[1][k]) for k in range(4))

    def _tangent_at(self, i: int, frac: float) -> float:
        h = self.t[i + 1] - self.t[i]
        _, d1, _, _ = self._eval(i, frac * h)
        return math.atan2(d1[1], d1[0])

    def _theta_at(self, t: float) -> float:
        if self.theta is None:
            return 0.0
        return float(np.interp(t, self.t, self.theta))

    def sample(self, t: float) -> Reference:
        """Return the reference at ``t`` [s]."""
        if t <= self.t[0]:
            th0: float = self._th_start  # type: ignore[attr-defined]
            return Reference(t, self.x[0], self.y[0], th0, 0.0, 0.0, 0.0, 0.0)
        if t >= self.t[-1]:
            th1: float = self._th_end  # type: ignore[attr-defined]
            return Reference(t, self.x[-1], self.y[-1], th1, 0.0, 0.0, 0.0, 0.0)
        i = min(bisect.bisect_right(self.t, t) - 1, len(self.t) - 2)
        pos, d1, d2, d3 = self._eval(i, t - self.t[i])
        return _curve_reference(t, d1, d2, d3, pos, self._theta_at(t))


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
        raise ValueError(msg) from exc
    rows = list(csv.reader(text.splitlines()))
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if not rows:
        msg = f'waypoints file {str(path)!r} is empty'
        raise ValueError(msg)
    header = [c.strip().lower() for c in rows[0]]
    for need in ('t', 'x', 'y'):
        if need not in header:
            msg = (f'waypoints file {str(path)!r}: header {rows[0]!r} lacks column {need!r}'
                   ' (need t,x,y[,theta])')
            raise ValueError(msg)
    cols: dict[str, list[float]] = {k: [] for k in header}
    for lineno, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            msg = (f'waypoints file {str(path)!r} row {lineno}: {len(row)} fields,'
                   f' header has {len(header)}')
            raise ValueError(msg)
        for name, cell in zip(header, row):
            try:
                val = float(cell)
            except ValueError:
                msg = (f'waypoints file {str(path)!r} row {lineno} column {name!r}:'
                       f' {cell!r} is not a number')
                raise ValueError(msg) from None
            if not math.isfinite(val):
                msg = (f'waypoints file {str(path)!r} row {lineno} column {name!r}:'
                       f' {cell!r} is not finite')
                raise ValueError(msg)
            cols[name].append(val)
        if len(cols['t']) > 1 and not cols['t'][-1] > cols['t'][-2]:
            msg = (f'waypoints file {str(path)!r} row {lineno}: t={cols["t"][-1]!r} must be'
                   f' greater than the previous row\'s t={cols["t"][-2]!r} (t must increase)')
            raise ValueError(msg)
    theta: Sequence[float] | None = cols.get('theta')
    try:
        return Waypoints(tuple(cols['t']), tuple(cols['x']), tuple(cols['y']),
                         tuple(theta) if theta is not None else None)
    except ValueError as exc:
        msg = f'waypoints file {str(path)!r}: {exc}'
        raise ValueError(msg) from None
