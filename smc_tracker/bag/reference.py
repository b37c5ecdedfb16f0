"""
A run's reference at its odometry stamps: recorded trajectories evaluated, or points interpolated.

The rows (stamp, x, y, theta, v, w, a, alpha, time from start) of either
source of :func:`smc_tracker.bag.read.read_run`: the trajectories the
controller tracked (``active_trajectory``) each evaluated from its start
(:func:`trajectory_rows`), or the streamed ``reference`` points interpolated
between the points around each stamp (:func:`stream_rows`). Rows of a
topic are put in stamp order, one per stamp, by :func:`by_stamp` (the
odometry's too).
"""

from __future__ import annotations

import numpy as np

from smc_tracker.core.references import Reference
from smc_tracker.core.trajectory import interpolate, SampledTrajectory

__all__ = ['STREAM_GAP', 'by_stamp', 'trajectory_rows', 'stream_rows']

STREAM_GAP = 0.5        # [s] streamed points further apart than this are not interpolated


def by_stamp(a: np.ndarray) -> np.ndarray:
    """
    Rows in stamp order (column 0), one per stamp; ``a`` itself when they already are.

    Of rows with the same stamp the first received is kept: in lockstep the
    robot resends an odometry message no command answered (``lockstep_resend``)
    and the reference publisher answers it again, so a start held for a while
    leaves the same stamp several times in the bag.
    """
    if len(a) < 2:
        return a
    if not bool(np.all(a[1:, 0] >= a[:-1, 0])):
        a = a[np.argsort(a[:, 0], kind='stable')]
    new = a[1:, 0] != a[:-1, 0]
    if bool(np.all(new)):
        return a
    return a[np.concatenate(([True], new))]


def trajectory_rows(trajs: list[tuple[float, SampledTrajectory]],
                    odom_t: np.ndarray) -> np.ndarray:
    """
    Return reference rows (stamp, pose, velocities, accelerations, t from start) at odom_t.

    Each odometry stamp takes the trajectory that started last at or before
    it (a re-plan replaces the previous one from its start); stamps before
    the first start have no reference.
    """
    trajs = sorted(trajs, key=lambda st: st[0])
    starts = np.array([st for st, _ in trajs])
    rows = []
    for s in odom_t:
        i = int(np.searchsorted(starts, s + 1e-9, side='right')) - 1
        if i < 0:
            continue
        start, traj = trajs[i]
        r = traj.sample(float(s - start))
        rows.append((s, r.x, r.y, r.theta, r.v, r.w, r.a, r.alpha, s - start))
    return np.array(rows).reshape(-1, 9)


def _row_ref(row: np.ndarray, t: float) -> Reference:
    return Reference(t, *map(float, row[1:8]))


def stream_rows(ra: np.ndarray, odom_t: np.ndarray) -> np.ndarray:
    """
    Return the streamed reference rows at the odometry stamps ``odom_t`` (plus the last point).

    A stamp equal to a point's (1 ns) takes that point; a stamp between two
    points the reference interpolated between them in the stamps' time axis
    (:func:`~smc_tracker.core.trajectory.interpolate`, the controller's
    ``points`` input); between points further apart than :data:`STREAM_GAP`,
    or of different starts (their ``time_from_start`` does not advance with
    the stamp: the start moved), the earlier point's arc. Stamps before the
    first point have no row; after the last one the last point holds (the
    latest at or before, as
    :func:`~smc_tracker.analysis.align.aligned_series` looks it up).
    """
    if len(ra) < 2 or len(odom_t) == 0:
        return ra
    st = ra[:, 0]
    tol = 1e-9
    rows = []
    idx = np.searchsorted(st, odom_t + tol, side='right') - 1
    for s, i in zip(odom_t.tolist(), idx.tolist()):
        if i < 0 or i >= len(ra) - 1:
            continue   # before the first point; after the last one, the last point
        p, q = ra[i], ra[i + 1]
        if s - p[0] <= tol:
            rows.append(p)
            continue
        h = float(q[0] - p[0])
        rp = _row_ref(p, float(p[8]))
        if h > STREAM_GAP or abs((q[8] - p[8]) - h) > 1e-6:
            r = interpolate(rp, rp._replace(t=rp.t + 1.0), rp.t + (s - p[0]), 'arc')
        else:
            r = interpolate(rp, _row_ref(q, rp.t + h), rp.t + (s - p[0]))
        rows.append(np.array((s, r.x, r.y, r.theta, r.v, r.w, r.a, r.alpha, r.t)))
    rows.append(ra[-1])
    return by_stamp(np.array(rows).reshape(-1, 9))
