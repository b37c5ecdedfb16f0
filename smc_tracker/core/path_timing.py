"""
Time-parameterise a planner's path (poses, no timing) into a trackable trajectory.

:func:`time_plan` turns a list of poses (x [m], y [m], yaw [rad] or NaN for
"no heading") into a :class:`~smc_tracker.core.trajectory.SampledTrajectory`:

1. **Join.** If the robot's pose is known and the first pose is further than
   ``join_distance`` from it, the robot's position is put in front, so the
   trajectory starts where the robot is.
2. **Direction.** A pose whose heading faces against the direction of travel
   (``cos(yaw - chord direction) < 0`` at both ends of a segment that give a
   heading) marks the segment as reversing. The path is cut at every change
   of direction (a cusp) into pieces; each piece ends at rest there.
3. **Smoothing curve.** The poses of a piece are smoothed by a
   Whittaker-Henderson filter (minimise sum |p_i - q_i|^2 + lambda sum
   |second difference|^2, lambda = (``smoothing`` / mean spacing)^4; 0 keeps
   the poses) and joined by a natural cubic spline in x(u), y(u) over the
   chord length u: continuous curvature, so w_r is continuous.
4. **Arc length.** The spline is sampled densely, its arc length s measured,
   and resampled every ``spacing`` metres; the curvature kappa(s) comes from
   the spline's derivatives.
5. **Speed profile (forward-backward pass).** The speed limit at s is
   v_lim = min(v_max, sqrt(lateral_a_max / |kappa|), w_max / |kappa|). Forward:
   v_0 = the robot's current speed (if it drives the piece's way, else 0),
   v_{i+1} = min(v_lim, sqrt(v_i^2 + 2 a_max ds)); backward: the piece ends at
   rest, v_i = min(v_i, sqrt(v_{i+1}^2 + 2 a_max ds)). Each step has
   constant acceleration, dt_i = 2 ds / (v_i + v_{i+1}).
6. **Points.** Each sample gives (t, x, y, theta, v, w = kappa |v|, a, alpha)
   with theta the tangent (plus pi when reversing) and v negative when
   reversing; a and alpha are central differences in time.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Sequence

import numpy as np

from smc_tracker.core.references import Reference
from smc_tracker.core.trajectory import SampledTrajectory, TrajectoryError

__all__ = ['PlanLimits', 'time_plan', 'plan_directions']

_DENSE = 20   # spline samples per pose interval when measuring the arc length


@dataclass(frozen=True)
class PlanLimits:
    """Limits and options of the time parameterisation."""

    v_max: float = 1.0             # [m/s]
    a_max: float = 1.0             # [m/s^2] along the path
    lateral_a_max: float = 1.0     # [m/s^2] v^2 |kappa|
    w_max: float = 2.0             # [rad/s] v |kappa|
    spacing: float = 0.02          # [m] arc-length step of the samples
    smoothing: float = 0.0         # [m] length scale of the smoothing (0 = interpolate)
    join_distance: float = 0.05    # [m] prepend the robot's position beyond this

    def __post_init__(self) -> None:
        for name in ('v_max', 'a_max', 'lateral_a_max', 'w_max', 'spacing'):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0.0):
                msg = f'plan.{name} must be a finite number > 0, got {val!r}'
                raise ValueError(msg)
        for name in ('smoothing', 'join_distance'):
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0.0):
                msg = f'plan.{name} must be a finite number >= 0, got {val!r}'
                raise ValueError(msg)


def _natural_spline(u: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Second derivatives of the natural cubic spline through (u, y)."""
    n = len(u)
    m = np.zeros(n)
    if n < 3:
        return m
    h = np.diff(u)
    a = np.zeros((n - 2, n - 2))
    rhs = 6.0 * (np.diff(y[1:]) / h[1:] - np.diff(y[:-1]) / h[:-1])
    idx = np.arange(n - 2)
    a[idx, idx] = 2.0 * (h[:-1] + h[1:])
    a[idx[1:], idx[1:] - 1] = h[1:-1]
    a[idx[:-1], idx[:-1] + 1] = h[1:-1]
    m[1:-1] = np.linalg.solve(a, rhs)
    return m


def _spline_eval(u: np.ndarray, y: np.ndarray, m: np.ndarray,
                 q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Value, first and second derivative of the spline at ``q``."""
    i = np.clip(np.searchsorted(u, q, side='right') - 1, 0, len(u) - 2)
    h = u[i + 1] - u[i]
    s = q - u[i]
    c = (y[i + 1] - y[i]) / h - h * (2.0 * m[i] + m[i + 1]) / 6.0
    val = y[i] + c * s + 0.5 * m[i] * s * s + (m[i + 1] - m[i]) * s ** 3 / (6.0 * h)
    d1 = c + m[i] * s + 0.5 * (m[i + 1] - m[i]) * s * s / h
    d2 = m[i] + (m[i + 1] - m[i]) * s / h
    return val, d1, d2


def _whittaker(p: np.ndarray, lam: float) -> np.ndarray:
    """Whittaker-Henderson smoothing of the rows of ``p`` with fixed end points."""
    n = len(p)
    if lam <= 0.0 or n < 4:
        return p
    d = np.zeros((n - 2, n))
    idx = np.arange(n - 2)
    d[idx, idx], d[idx, idx + 1], d[idx, idx + 2] = 1.0, -2.0, 1.0
    a = np.eye(n) + lam * d.T @ d
    out = np.linalg.solve(a, p)
    out[0], out[-1] = p[0], p[-1]
    return out


def plan_directions(xy: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """+1 / -1 per segment: -1 where the given headings face against the travel."""
    seg = np.diff(xy, axis=0)
    phi = np.arctan2(seg[:, 1], seg[:, 0])
    out = np.ones(len(seg))
    for i, ph in enumerate(phi):
        votes = [math.cos(yaw[j] - ph) for j in (i, i + 1) if math.isfinite(yaw[j])]
        if votes and all(c < 0.0 for c in votes):
            out[i] = -1.0
    return out


def _piece(xy: np.ndarray, sign: float, lim: PlanLimits, v_start: float,
           t0: float) -> list[Reference]:
    """Return the timed samples of one piece (one direction), from ``v_start`` to rest."""
    if lim.smoothing > 0.0 and len(xy) >= 4:
        spacing = float(np.mean(np.hypot(*np.diff(xy, axis=0).T)))
        xy = _whittaker(xy, (lim.smoothing / max(spacing, 1e-9)) ** 4)
    u = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    mx = _natural_spline(u, xy[:, 0])
    my = _natural_spline(u, xy[:, 1])
    dense = np.linspace(0.0, u[-1], max(2, (len(u) - 1) * _DENSE + 1))
    dx, dy = _spline_eval(u, xy[:, 0], mx, dense), _spline_eval(u, xy[:, 1], my, dense)
    s_dense = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(dx[0]), np.diff(dy[0])))])
    length = float(s_dense[-1])
    n = max(2, int(math.ceil(length / lim.spacing)) + 1)
    s = np.linspace(0.0, length, n)
    uq = np.interp(s, s_dense, dense)
    x, x1, x2 = _spline_eval(u, xy[:, 0], mx, uq)
    y, y1, y2 = _spline_eval(u, xy[:, 1], my, uq)
    sp = np.hypot(x1, y1)
    kappa = (x1 * y2 - y1 * x2) / np.maximum(sp, 1e-12) ** 3
    heading = np.unwrap(np.arctan2(y1, x1)) + (0.0 if sign > 0 else math.pi)
    with np.errstate(divide='ignore'):
        v_lim = np.minimum.reduce([np.full(n, lim.v_max),
                                   np.sqrt(lim.lateral_a_max / np.abs(kappa)),
                                   lim.w_max / np.abs(kappa)])
    ds = np.diff(s)
    v = np.empty(n)
    v[0] = min(max(v_start, 0.0), v_lim[0])
    for i in range(n - 1):
        v[i + 1] = min(v_lim[i + 1], math.sqrt(v[i] ** 2 + 2.0 * lim.a_max * ds[i]))
    v[-1] = 0.0
    for i in range(n - 2, -1, -1):
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2.0 * lim.a_max * ds[i]))
    dt = 2.0 * ds / np.maximum(v[:-1] + v[1:], 1e-12)
    t = t0 + np.concatenate([[0.0], np.cumsum(dt)])
    w = kappa * v
    acc = np.gradient(v, t) if n > 2 else np.zeros(n)
    alpha = np.gradient(w, t) if n > 2 else np.zeros(n)
    acc[0] = acc[0] if v[0] > 0.0 or n <= 2 else (v[1] ** 2 - v[0] ** 2) / (2.0 * ds[0])
    acc[-1] = -(v[-2] ** 2) / (2.0 * ds[-1])
    return [Reference(float(t[i]), float(x[i]), float(y[i]), float(heading[i]),
                      float(sign * v[i]), float(w[i]), float(sign * acc[i]), float(alpha[i]))
            for i in range(n)]


def time_plan(poses: Sequence[tuple[float, float, float]], lim: PlanLimits,
              start_state: Sequence[float] | None = None,
              max_points: int = 0) -> SampledTrajectory:
    """
    Time-parameterise ``poses`` (x [m], y [m], yaw [rad] or NaN) under ``lim``.

    ``start_state`` (x, y, theta, v, w) of the robot, if known, gives the
    start (join) and the start speed. Raises TrajectoryError for a path
    with fewer than 2 distinct poses, non-finite positions or too many points.
    """
    if len(poses) < 2:
        msg = f'plan has {len(poses)} pose(s); a path needs at least 2'
        raise TrajectoryError(msg)
    pts = [(float(x), float(y), float(th)) for x, y, th in poses]
    for i, (x, y, _th) in enumerate(pts):
        if not (math.isfinite(x) and math.isfinite(y)):
            msg = f'plan poses[{i}].position = ({x!r}, {y!r}) is not finite'
            raise TrajectoryError(msg)
    v_robot = 0.0
    if start_state is not None:
        rx, ry, rth, rv = (float(c) for c in start_state[:4])
        if math.hypot(pts[0][0] - rx, pts[0][1] - ry) > lim.join_distance:
            pts.insert(0, (rx, ry, rth))
        v_robot = rv
    kept = [pts[0]]
    for p in pts[1:]:
        if math.hypot(p[0] - kept[-1][0], p[1] - kept[-1][1]) > 1e-6:
            kept.append(p)
    if len(kept) < 2:
        msg = f'plan has {len(poses)} poses but fewer than 2 distinct positions'
        raise TrajectoryError(msg)
    xy = np.array([[p[0], p[1]] for p in kept])
    yaw = np.array([p[2] for p in kept])
    dirs = plan_directions(xy, yaw)
    out: list[Reference] = []
    start = 0
    t0 = 0.0
    for i in range(1, len(dirs) + 1):
        if i == len(dirs) or dirs[i] != dirs[start]:
            sign = float(dirs[start])
            v0 = abs(v_robot) if (not out and v_robot * sign > 0.0) else 0.0
            piece = _piece(xy[start:i + 1], sign, lim, v0, t0)
            if out:
                # the cusp: the previous piece's last point (at rest) starts this one too;
                # headings unwrapped onward from it
                shift = round((out[-1].theta - piece[0].theta) / (2.0 * math.pi))
                tshift = out[-1].t - piece[0].t
                piece = [r._replace(t=r.t + tshift, theta=r.theta + 2.0 * math.pi * shift)
                         for r in piece[1:]]
            out.extend(piece)
            t0 = out[-1].t
            start = i
    return SampledTrajectory.from_points(out, max_points, 'plan')
