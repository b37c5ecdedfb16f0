"""
Time-parameterise a planner's path (poses, no timing) into a trackable trajectory.

:func:`time_plan` turns a list of poses (x [m], y [m], yaw [rad] or NaN for
"no heading") into a :class:`~smc_tracker.core.trajectory.SampledTrajectory`:

1. **Join.** If the robot's pose is known and the first pose is further than
   ``join_distance`` from it, the robot's position is put in front, so the
   trajectory starts where the robot is.
2. **Direction.** A pose whose heading faces against the direction of travel
   (``cos(yaw - chord direction) < 0`` at both ends of a segment that give a
   heading) marks the segment as reversing. A cusp is found from the motion
   too: a pose where the displacements into and out of it point against each
   other (negative dot product, a turn > 90 deg), whatever the headings say.
   The path is cut at every change of direction and every such cusp into
   pieces; each piece ends at rest there, and where the next piece starts
   with another heading the robot turns on the spot (a quintic in the
   heading with zero rate at both ends, duration 15/8 |dtheta| / w_max, so
   the rate stays within ``w_max``).
3. **Smoothing curve.** The poses of a piece are smoothed by a
   Whittaker-Henderson filter (minimise sum |p_i - q_i|^2 + lambda sum
   |second difference|^2, lambda = (``smoothing`` / mean spacing)^4; 0 keeps
   the poses) and joined by a natural cubic spline in x(u), y(u) over the
   chord length u: continuous curvature, so w_r is continuous.
4. **Arc length.** The spline is sampled densely (20 samples per interval), its
   arc length s measured,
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

Every step is linear in the number of poses, in time and memory: the
spline's tridiagonal system and the filter's pentadiagonal one are solved
by cyclic reduction (no n x n matrix), the arc length is measured in
chunks and the forward-backward pass is a running minimum. A plan whose
polyline alone, at ``spacing``, gives more than ``max_points`` points is
refused before any of this.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Sequence

import numpy as np

from smc_tracker.core.banded import block_tridiagonal
from smc_tracker.core.references import Reference
from smc_tracker.core.trajectory import SampledTrajectory
from smc_tracker.errors import BadConfigError, TrajectoryError

__all__ = ['PlanLimits', 'time_plan', 'time_goto', 'plan_directions', 'motion_cusps']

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
                raise BadConfigError(msg)
        for name in ('smoothing', 'join_distance'):
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0.0):
                msg = f'plan.{name} must be a finite number >= 0, got {val!r}'
                raise BadConfigError(msg)


def _natural_spline(u: np.ndarray, y: np.ndarray) -> np.ndarray:
    """
    Second derivatives of the natural cubic spline through (u, y), each column of ``y``.

    m_0 = m_{n-1} = 0 and h_{i-1} m_{i-1} + 2 (h_{i-1} + h_i) m_i + h_i m_{i+1}
    = 6 ((y_{i+1} - y_i) / h_i - (y_i - y_{i-1}) / h_{i-1}): a tridiagonal
    system (1 x 1 blocks), solved in O(n).
    """
    n = len(u)
    m = np.zeros(y.shape)
    if n < 3:
        return m
    h = np.diff(u)
    dy = np.diff(y, axis=0) / h[:, None]
    rhs = 6.0 * (dy[1:] - dy[:-1])
    k = n - 2
    sub = np.zeros((k, 1, 1))
    sup = np.zeros((k, 1, 1))
    sub[1:, 0, 0] = h[1:-1]
    sup[:-1, 0, 0] = h[1:-1]
    diag = (2.0 * (h[:-1] + h[1:]))[:, None, None]
    m[1:-1] = block_tridiagonal(sub, diag, sup, rhs[:, None, :])[:, 0, :]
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
    """
    Whittaker-Henderson smoothing of the rows of ``p`` with fixed end points.

    Solves (I + lam D^T D) q = p, D the (n-2) x n second difference: the
    matrix is symmetric positive definite and pentadiagonal, i.e. block
    tridiagonal in 2 x 2 blocks, solved by cyclic reduction in O(n).
    """
    n = len(p)
    if lam <= 0.0 or n < 4:
        return p
    n2 = n + (n % 2)       # an even size: a decoupled identity row if n is odd
    d0 = np.ones(n2)
    d1 = np.zeros(n2)      # M[i, i+1]
    d2 = np.zeros(n2)      # M[i, i+2]
    dtd0, dtd1, dtd2 = np.zeros(n), np.zeros(n - 1), np.zeros(n - 2)
    coef = (1.0, -2.0, 1.0)   # a row of D at the columns k, k+1, k+2
    for a in range(3):
        for b in range(a, 3):
            band = (dtd0, dtd1, dtd2)[b - a]
            band[a:a + n - 2] += coef[a] * coef[b]
    d0[:n] = 1.0 + lam * dtd0
    d1[:n - 1] = lam * dtd1
    d2[:n - 2] = lam * dtd2
    k = n2 // 2
    e, o = np.arange(0, n2, 2), np.arange(1, n2, 2)
    diag = np.empty((k, 2, 2))
    diag[:, 0, 0], diag[:, 1, 1] = d0[e], d0[o]
    diag[:, 0, 1] = diag[:, 1, 0] = d1[e]
    sup = np.zeros((k, 2, 2))      # M[2j:2j+2, 2j+2:2j+4]
    sup[:-1, 0, 0] = d2[e[:-1]]
    sup[:-1, 1, 0] = d1[o[:-1]]
    sup[:-1, 1, 1] = d2[o[:-1]]
    sub = np.zeros((k, 2, 2))
    sub[1:] = np.transpose(sup[:-1], (0, 2, 1))
    rhs = np.zeros((n2, p.shape[1]))
    rhs[:n] = p
    out = block_tridiagonal(sub, diag, sup, rhs.reshape(k, 2, p.shape[1])).reshape(n2, -1)[:n]
    out[0], out[-1] = p[0], p[-1]
    return out


def plan_directions(xy: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """+1 / -1 per segment: -1 where the given headings face against the travel."""
    seg = np.diff(xy, axis=0)
    phi = np.arctan2(seg[:, 1], seg[:, 0])
    with np.errstate(invalid='ignore'):
        c0 = np.cos(yaw[:-1] - phi)      # NaN where the pose gives no heading
        c1 = np.cos(yaw[1:] - phi)
    has0, has1 = np.isfinite(c0), np.isfinite(c1)
    against = ((has0 | has1) & (~has0 | (np.where(has0, c0, 1.0) < 0.0))
               & (~has1 | (np.where(has1, c1, 1.0) < 0.0)))
    return np.where(against, -1.0, 1.0)


def motion_cusps(xy: np.ndarray) -> np.ndarray:
    """
    Return the poses where the motion reverses: consecutive displacements turn > 90 deg.

    A pose ``i`` (0 < i < n-1) is a cusp when the displacement into it and
    the one out of it point against each other (negative dot product),
    whatever the headings say: a hairpin whose headings follow the travel.
    """
    seg = np.diff(xy, axis=0)
    dot = np.einsum('ij,ij->i', seg[:-1], seg[1:])
    return np.nonzero(dot < 0.0)[0] + 1


def _arc_length(u: np.ndarray, xy: np.ndarray, mx: np.ndarray,
                my: np.ndarray) -> np.ndarray:
    """
    Arc length s at _DENSE evenly spaced samples per interval of ``u`` and at its end.

    Sample j lies in the interval i = min(j // _DENSE, n - 2) at
    u_i + h_i (j - i _DENSE) / _DENSE. Evaluated in chunks of intervals, so
    the memory beyond the result is bounded.
    """
    n_int = len(u) - 1
    h = np.diff(u)
    s = np.empty(n_int * _DENSE + 1)
    s[0] = 0.0
    frac = np.arange(1, _DENSE + 1) / _DENSE
    chunk = 4096
    for lo in range(0, n_int, chunk):
        hi = min(n_int, lo + chunk)
        i = np.arange(lo, hi)
        ss = h[i, None] * frac[None, :]          # the local coordinate of each sample
        cx = []
        for yv, m in ((xy[:, 0], mx), (xy[:, 1], my)):
            c = (yv[i + 1] - yv[i]) / h[i] - h[i] * (2.0 * m[i] + m[i + 1]) / 6.0
            val = (yv[i, None] + ss * (c[:, None] + ss * (0.5 * m[i, None]
                                                          + ss * ((m[i + 1] - m[i])
                                                                  / (6.0 * h[i]))[:, None])))
            cx.append(val)
            del c
        x0 = np.concatenate([[xy[lo, 0]], cx[0].ravel()])
        y0 = np.concatenate([[xy[lo, 1]], cx[1].ravel()])
        s[lo * _DENSE + 1:hi * _DENSE + 1] = (s[lo * _DENSE]
                                              + np.cumsum(np.hypot(np.diff(x0), np.diff(y0))))
    return s


def _dense_u(u: np.ndarray, j: np.ndarray, frac: np.ndarray) -> np.ndarray:
    """Return u at the fractional dense sample j + frac (0 <= frac <= 1) of _arc_length."""
    i = np.minimum(j // _DENSE, len(u) - 2)
    h = u[i + 1] - u[i]
    out: np.ndarray = np.minimum(u[i] + h * ((j - i * _DENSE) + frac) / _DENSE, u[-1])
    return out


def _speed_profile(s: np.ndarray, v_lim: np.ndarray, v_start: float,
                   a_max: float) -> np.ndarray:
    """
    Return the speeds of the forward-backward pass, on q = v^2 in closed form.

    Forward, q_{i+1} = min(v_lim_{i+1}^2, q_i + 2 a_max ds_i), unrolls to
    q_i = S_i + min_{j <= i} (L_j - S_j) with S = cumulative 2 a_max ds and
    L_j = v_lim_j^2 (L_0 = v_start^2 within the limit): a running minimum.
    Backward, q_i = min(q_i, q_{i+1} + 2 a_max ds_i) with the end at rest,
    is q_i = min_{j >= i} (q_j + S_j) - S_i. O(n), no loop in Python.
    """
    big_s = 2.0 * a_max * s
    lq = v_lim * v_lim
    lq[0] = min(max(v_start, 0.0), v_lim[0]) ** 2
    q = big_s + np.minimum.accumulate(lq - big_s)
    q[-1] = 0.0
    q = np.minimum.accumulate((q + big_s)[::-1])[::-1] - big_s
    q[-1] = 0.0
    v: np.ndarray = np.sqrt(np.maximum(q, 0.0))
    return v


def _piece(xy: np.ndarray, sign: float, lim: PlanLimits, v_start: float) -> np.ndarray:
    """
    Return the timed samples of one piece (one direction), from ``v_start`` to rest.

    An (n, 8) array, one row per sample in the order of ``Reference``'s fields
    (t from 0, x, y, theta, v, w, a, alpha).
    """
    if lim.smoothing > 0.0 and len(xy) >= 4:
        spacing = float(np.mean(np.hypot(*np.diff(xy, axis=0).T)))
        xy = _whittaker(xy, (lim.smoothing / max(spacing, 1e-9)) ** 4)
    u = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    mxy = _natural_spline(u, xy)
    mx, my = mxy[:, 0], mxy[:, 1]
    s_dense = _arc_length(u, xy, mx, my)
    length = float(s_dense[-1])
    n = max(2, int(math.ceil(length / lim.spacing)) + 1)
    s = np.linspace(0.0, length, n)
    # u at s: linear between the dense samples (as np.interp over them)
    j = np.clip(np.searchsorted(s_dense, s, side='right') - 1, 0, len(s_dense) - 2)
    gap = s_dense[j + 1] - s_dense[j]
    frac = np.where(gap > 0.0, (s - s_dense[j]) / np.where(gap > 0.0, gap, 1.0), 0.0)
    uq = _dense_u(u, j, np.clip(frac, 0.0, 1.0))
    del s_dense, j, gap, frac
    x, x1, x2 = _spline_eval(u, xy[:, 0], mx, uq)
    y, y1, y2 = _spline_eval(u, xy[:, 1], my, uq)
    sp = np.hypot(x1, y1)
    kappa = (x1 * y2 - y1 * x2) / np.maximum(sp, 1e-12) ** 3
    heading = np.unwrap(np.arctan2(y1, x1)) + (0.0 if sign > 0 else math.pi)
    del x1, x2, y1, y2, sp
    with np.errstate(divide='ignore'):
        v_lim = np.minimum.reduce([np.full(n, lim.v_max),
                                   np.sqrt(lim.lateral_a_max / np.abs(kappa)),
                                   lim.w_max / np.abs(kappa)])
    ds = np.diff(s)
    v = _speed_profile(s, v_lim, v_start, lim.a_max)
    dt = 2.0 * ds / np.maximum(v[:-1] + v[1:], 1e-12)
    t = np.concatenate([[0.0], np.cumsum(dt)])
    w = kappa * v
    acc = np.gradient(v, t) if n > 2 else np.zeros(n)
    alpha = np.gradient(w, t) if n > 2 else np.zeros(n)
    acc[0] = acc[0] if v[0] > 0.0 or n <= 2 else (v[1] ** 2 - v[0] ** 2) / (2.0 * ds[0])
    acc[-1] = -(v[-2] ** 2) / (2.0 * ds[-1])
    return np.stack([t, x, y, heading, sign * v, w, sign * acc, alpha], axis=1)


_TURN_TOL = 1e-6   # [rad] a heading change at a cusp beyond this is turned on the spot
_EPS = 1e-6        # [s] the interval from a piece's last point to the turn's start


def _turn(end: np.ndarray, heading: float, w_max: float) -> np.ndarray:
    """
    Turn on the spot at ``end`` (a row at rest) to ``heading`` [rad], within ``w_max`` [rad/s].

    Two rows at rest with zero accelerations: the interval between them is
    a trajectory ``turn`` (quintic in the heading, zero rate at both ends),
    whose peak rate is 15/8 |dtheta| / T, so T = 15/8 |dtheta| / w_max.
    """
    dur = 15.0 / 8.0 * abs(heading - end[3]) / w_max
    t0 = end[0] + _EPS
    return np.array([[t0, end[1], end[2], end[3], 0.0, 0.0, 0.0, 0.0],
                     [t0 + dur, end[1], end[2], heading, 0.0, 0.0, 0.0, 0.0]])


def _bad_point(arr: np.ndarray) -> int:
    """Index of the first row of (x, y) with a non-finite value, or -1."""
    bad = np.nonzero(~np.isfinite(arr[:, :2]).all(axis=1))[0]
    return int(bad[0]) if len(bad) else -1


def time_plan(poses: Sequence[tuple[float, float, float]], lim: PlanLimits,
              start_state: Sequence[float] | None = None,
              max_points: int = 0) -> SampledTrajectory:
    """
    Time-parameterise ``poses`` (x [m], y [m], yaw [rad] or NaN) under ``lim``.

    ``start_state`` (x, y, theta, v, w) of the robot, if known, gives the
    start (join) and the start speed. Raises TrajectoryError for a path
    with fewer than 2 distinct poses, non-finite positions or too many points
    (refused before the timing when the poses' polyline alone, at
    ``lim.spacing``, gives more than ``max_points``). Time and memory are
    linear in the number of poses.
    """
    if len(poses) < 2:
        msg = f'plan has {len(poses)} pose(s); a path needs at least 2'
        raise TrajectoryError(msg)
    arr = np.asarray(poses, dtype=float).reshape(len(poses), 3)
    i_bad = _bad_point(arr)
    if i_bad >= 0:
        msg = (f'plan poses[{i_bad}].position = ({float(arr[i_bad, 0])!r}, '
               f'{float(arr[i_bad, 1])!r}) is not finite')
        raise TrajectoryError(msg)
    v_robot = 0.0
    if start_state is not None:
        rx, ry, rth, rv = (float(c) for c in start_state[:4])
        if math.hypot(arr[0, 0] - rx, arr[0, 1] - ry) > lim.join_distance:
            arr = np.concatenate([[[rx, ry, rth]], arr])
        v_robot = rv
    # drop the poses within 1e-6 m of the last kept one
    xs, ys = arr[:, 0].tolist(), arr[:, 1].tolist()
    keep = [0]
    kx, ky = xs[0], ys[0]
    for i in range(1, len(xs)):
        if math.hypot(xs[i] - kx, ys[i] - ky) > 1e-6:
            keep.append(i)
            kx, ky = xs[i], ys[i]
    if len(keep) < 2:
        msg = f'plan has {len(poses)} poses but fewer than 2 distinct positions'
        raise TrajectoryError(msg)
    xy = arr[keep, :2]
    yaw = arr[keep, 2]
    if max_points > 0 and lim.smoothing == 0.0:
        # the curve through the poses is at least as long as their polyline
        poly = float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))
        if poly / lim.spacing + 1.0 > max_points:
            msg = (f'plan has at least {int(poly / lim.spacing) + 1} points ({poly:.6g} m at '
                   f'plan.spacing = {lim.spacing!r} m), more than max_trajectory_points = '
                   f'{max_points}')
            raise TrajectoryError(msg)
    dirs = plan_directions(xy, yaw)
    # a piece starts at a change of the heading-given direction or a cusp of the motion
    cuts = set(np.nonzero(dirs[1:] != dirs[:-1])[0] + 1) | set(motion_cusps(xy).tolist())
    bounds = [0] + sorted(int(c) for c in cuts) + [len(dirs)]
    out: list[np.ndarray] = []
    for start, stop in zip(bounds[:-1], bounds[1:]):
        sign = float(dirs[start])
        v0 = abs(v_robot) if (not out and v_robot * sign > 0.0) else 0.0
        piece = _piece(xy[start:stop + 1], sign, lim, v0)
        if not out:
            out.append(piece)
            continue
        # the cusp: the previous piece's last point (at rest) starts this one too;
        # headings unwrapped onward from it, a turn on the spot between the two headings
        end = out[-1][-1]
        piece[:, 3] += 2.0 * math.pi * round((end[3] - piece[0, 3]) / (2.0 * math.pi))
        if abs(piece[0, 3] - end[3]) > _TURN_TOL:
            turn = _turn(end, float(piece[0, 3]), lim.w_max)
            out.append(turn)
            piece[:, 0] += turn[1, 0] + _EPS
        else:
            piece = piece[1:]
            piece[:, 0] += end[0]
        out.append(piece)
    return _trajectory(np.concatenate(out), max_points)


def _trajectory(rows: np.ndarray, max_points: int) -> SampledTrajectory:
    """
    Return the trajectory of the rows (n, 8), validated in bulk.

    Rows that pass (finite, t >= 0 and increasing, at most ``max_points``)
    become the trajectory directly; otherwise ``from_points`` names the bad
    point and field.
    """
    t = rows[:, 0]
    ok = (np.isfinite(rows).all() and t[0] >= 0.0 and bool(np.all(np.diff(t) > 0.0))
          and not (max_points > 0 and len(rows) > max_points))
    refs = list(map(Reference._make, rows.tolist()))
    if not ok:
        return SampledTrajectory.from_points(refs, max_points, 'plan')
    return SampledTrajectory(tuple(refs))


def time_goto(start_state: Sequence[float], goal: tuple[float, float, float],
              lim: PlanLimits) -> SampledTrajectory:
    """
    Time an untimed go-to: from the robot to ``goal`` (x [m], y [m], theta [rad]).

    A one-point trajectory names where to be, not when. It is timed as the
    plan of the straight segment from the robot's position (``start_state``
    = x, y, theta, v, w) to the goal under ``lim`` (so at most ``lim.v_max``,
    ``lim.a_max`` and ``lim.w_max``; driven backwards when the goal's heading
    faces against the segment, as a plan's pose would), then a turn on the
    spot to the goal's heading (within ``lim.w_max``). A robot at rest facing
    elsewhere turns on the spot to the segment first. A goal within 1e-6 m of
    the robot is the turn alone, from the robot's heading.
    """
    rx, ry, rth = (float(c) for c in start_state[:3])
    gx, gy, gth = (float(c) for c in goal)
    if math.hypot(gx - rx, gy - ry) > 1e-6:
        move = time_plan([(rx, ry, math.nan), (gx, gy, gth)], lim, start_state, 0)
        rows = np.array(move.points, dtype=float)
        rows[:, 3] += rth + math.remainder(rows[0, 3] - rth, 2.0 * math.pi) - rows[0, 3]
        if abs(rows[0, 3] - rth) > _TURN_TOL and abs(float(start_state[3])) < 1e-3:
            # at rest, facing elsewhere: turn on the spot to the segment first
            here = np.array([0.0, rx, ry, rth, 0.0, 0.0, 0.0, 0.0])
            turn = _turn(here, float(rows[0, 3]), lim.w_max)
            rows[:, 0] += turn[1, 0] + _EPS
            rows = np.concatenate([here[None], turn, rows])
    else:
        rows = np.array([[0.0, rx, ry, rth, 0.0, 0.0, 0.0, 0.0]])
    end = rows[-1]
    heading = end[3] + math.remainder(gth - end[3], 2.0 * math.pi)
    if abs(heading - end[3]) > _TURN_TOL:
        rows = np.concatenate([rows, _turn(end, heading, lim.w_max)])
    return _trajectory(rows, 0)
