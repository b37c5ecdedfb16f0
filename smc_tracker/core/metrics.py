"""
Tracking metrics: one definition, used by ``simulate``, ``run`` and ``analyze``.

All metrics take time-stamped samples (possibly non-uniform, as in a bag):
``t`` [s], posture errors ``xe, ye`` [m] and ``the`` [rad], surfaces
``s1, s2`` and controls ``u1, u2``. Time averages weight each sample by the
time until the next one (sample-and-hold), so a uniform simulation and a bag
of the same run give the same numbers.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ['METRIC_KEYS', 'compute_metrics', 'reaching_time', 'settling_time',
           'rms', 'chattering_index', 'control_effort', 'metrics_of_run']

METRIC_KEYS = ('reaching_time_s', 'settling_time_s', 'rms_position_error_m',
               'steady_rms_position_error_m', 'final_position_error_m',
               'final_heading_error_rad', 'chattering_index', 'control_effort', 'finite',
               'diverged_at_s')

SETTLE_POSITION = 0.05   # [m]
SETTLE_HEADING = 0.05    # [rad]
REACH_THRESHOLD = 0.05   # [m/s, rad/s] on |s1|, |s2|


def _weights(t: np.ndarray) -> np.ndarray:
    """Hold durations of each sample; the last sample gets the median step."""
    if len(t) < 2:
        return np.ones(len(t))
    dt = np.diff(t)
    return np.append(dt, np.median(dt))


def _first_time_after_which(t: np.ndarray, ok: np.ndarray) -> float | None:
    """First sample time after which ``ok`` holds to the end; None if the last sample fails."""
    if len(t) == 0 or not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    if len(bad) == 0:
        return float(t[0])
    return float(t[bad[-1] + 1])


def reaching_time(t: np.ndarray, s1: np.ndarray, s2: np.ndarray,
                  threshold: float = REACH_THRESHOLD) -> float | None:
    """
    Reaching time [s]: the first time after which |s1| and |s2| stay below ``threshold``.

    Measured from the first sample; None if the surfaces are not both below
    the threshold at the end of the run.
    """
    ok = (np.abs(s1) < threshold) & (np.abs(s2) < threshold)
    r = _first_time_after_which(t, ok)
    return None if r is None else r - float(t[0])


def settling_time(t: np.ndarray, pos_err: np.ndarray, head_err: np.ndarray,
                  pos_tol: float = SETTLE_POSITION,
                  head_tol: float = SETTLE_HEADING) -> float | None:
    """
    Settling time [s]: first time after which position error < 0.05 m and |th_e| < 0.05 rad.

    For the rest of the run; None (null) if never.
    """
    ok = (pos_err < pos_tol) & (np.abs(head_err) < head_tol)
    r = _first_time_after_which(t, ok)
    return None if r is None else r - float(t[0])


def rms(t: np.ndarray, x: np.ndarray) -> float:
    """Time-weighted root mean square of ``x``."""
    w = _weights(t)
    return float(math.sqrt(np.sum(w * x * x) / np.sum(w))) if len(t) else math.nan


def chattering_index(t: np.ndarray, u1: np.ndarray, u2: np.ndarray) -> float:
    """
    Chattering index: total variation of u per second of run.

    (sum |u1[k+1] - u1[k]| + sum |u2[k+1] - u2[k]|) / (t_end - t_start), in
    [m/s^3 + rad/s^3]: a smooth control of bounded slope scores its mean
    slope; a control that switches sign every step scores ~2 |u| / dt.
    """
    span = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    if span <= 0.0:
        return 0.0
    return float((np.sum(np.abs(np.diff(u1))) + np.sum(np.abs(np.diff(u2)))) / span)


def control_effort(t: np.ndarray, u1: np.ndarray, u2: np.ndarray) -> float:
    """Control effort: time integral of u1^2 + u2^2 over the run [(m/s^2)^2 s + (rad/s^2)^2 s]."""
    return float(np.sum(_weights(t) * (u1 * u1 + u2 * u2)))


def compute_metrics(t: Any, xe: Any, ye: Any, the: Any, s1: Any, s2: Any, u1: Any, u2: Any,
                    diverged_at: float | None = None) -> dict[str, Any]:
    """
    All metrics of one run, keyed as in ``smc-tracker simulate --json``.

    A run that diverged is measured up to its last finite sample; ``finite``
    is then false and ``diverged_at_s`` the time of the first non-finite value.
    """
    arrs = [np.asarray(a, dtype=float) for a in (t, xe, ye, the, s1, s2, u1, u2)]
    n = min(len(a) for a in arrs)
    t, xe, ye, the, s1, s2, u1, u2 = (a[:n] for a in arrs)
    fin = np.isfinite(xe) & np.isfinite(ye) & np.isfinite(the) & np.isfinite(s1) \
        & np.isfinite(s2) & np.isfinite(u1) & np.isfinite(u2)
    finite = bool(fin.all()) and (diverged_at is None or math.isnan(diverged_at))
    if not fin.all():
        cut = int(np.argmin(fin))
        if diverged_at is None or math.isnan(diverged_at):
            diverged_at = float(t[cut])
        t, xe, ye, the, s1, s2, u1, u2 = (a[:cut] for a in (t, xe, ye, the, s1, s2, u1, u2))
    pe = np.hypot(xe, ye)
    out: dict[str, Any] = dict.fromkeys(METRIC_KEYS)
    out['finite'] = finite
    out['diverged_at_s'] = None if finite else diverged_at
    if len(t) == 0:
        return out
    half = t >= t[0] + 0.5 * (t[-1] - t[0])
    out.update({
        'reaching_time_s': reaching_time(t, s1, s2) if finite else None,
        'settling_time_s': settling_time(t, pe, the) if finite else None,
        'rms_position_error_m': rms(t, pe),
        'steady_rms_position_error_m': rms(t[half], pe[half]),
        'final_position_error_m': float(pe[-1]),
        'final_heading_error_rad': float(abs(the[-1])),
        'chattering_index': chattering_index(t, u1, u2),
        'control_effort': control_effort(t, u1, u2),
    })
    return out


def metrics_of_run(run: dict[str, Any]) -> dict[str, Any]:
    """Metrics of one run dict of :meth:`SimResult.run` (errors at each control step)."""
    t = run['t'][:-1]
    return compute_metrics(t, run['xe'], run['ye'], run['the'], run['s1'], run['s2'],
                           run['u1'], run['u2'], run.get('diverged_at'))
