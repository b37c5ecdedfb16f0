"""
Tracking metrics: one definition, used by ``simulate``, ``run``, ``analyze`` and ``experiment``.

All metrics take time-stamped samples (possibly non-uniform, as in a bag):
``t`` [s], posture errors ``xe, ye`` [m] and ``the`` [rad], surfaces
``s1`` [m/s], ``s2`` [rad/s] and controls ``u1`` [m/s^2], ``u2`` [rad/s^2].
Time averages weight each sample by the time until the next one
(sample-and-hold), so a uniform simulation and a bag of the same run give the
same numbers. The definitions, and why each one is what it is, are in
``docs/paper.md`` (section "Metrics"); in short:

- **reaching time**: the FIRST time both surfaces are inside the band
  ``|s_i| <= eps_i``, with ``eps_i = max(0.05, 2 dt (k_i + l_i))``, i.e. at
  least twice the discrete switching band ``dt (k_i R + l_i)`` of a law
  applied every ``dt`` (R <= 1 inside the band for the three laws). For a
  piecewise reference it is measured again from the start of every segment
  (a segment starts where the reference velocities jump); the worst and the
  mean over the segments are reported.
- **settling time**: the time after which position error < 5 cm and
  |theta_e| < 0.05 rad hold to the end (of the run; per segment: of the
  segment). **posture convergence time**: the first time they both hold.
- **chattering**: per control channel, the RMS of the high-pass-filtered
  command over the sliding window, in the command's units. The high-pass is
  ``u - M[u]`` where ``M`` is the centred moving average of the linearly
  interpolated signal over ``CHATTER_WINDOW`` = 0.1 s (a box filter: gain ``1 - sinc(f T)``,
  below 0.016 at f <= 1 Hz, 1 at every multiple of 10 Hz). The sliding
  window is, in every segment, from its first band entry + T/2 to its end - T/2.
  A term that switches sign every step scores its amplitude at any ``dt``.
- ``u_total_variation_per_s``: the former ``chattering_index`` (sum |du| per
  second), renamed because it scales as 1/dt for the same behaviour.

Schema history: version 1 had ``reaching_time_s`` (the LAST entry into a fixed
0.05 band; now ``last_band_entry_s``) and ``chattering_index`` (now
``u_total_variation_per_s``).
"""

from __future__ import annotations

import math
from typing import Any, cast, Sequence, TypedDict

import numpy as np

from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.records import RunRecord

__all__ = ['METRIC_KEYS', 'SEGMENT_KEYS', 'METRIC_UNITS', 'SCHEMA_VERSION', 'Metrics',
           'compute_metrics', 'first_time', 'reaching_time', 'last_entry_time', 'settling_time',
           'reach_band', 'segment_starts', 'rms', 'moving_average', 'chattering_rms',
           'total_variation_rate', 'control_effort', 'metrics_of_run', 'control_period']

SCHEMA_VERSION = 2

METRIC_KEYS = (
    'schema_version', 'control_period_s', 'reach_band_s1', 'reach_band_s2',
    'reaching_time_first_entry_s', 'worst_segment_reaching_time_s',
    'mean_segment_reaching_time_s', 'segments', 'segments_reached', 'last_band_entry_s',
    'posture_convergence_s', 'settling_time_s', 'worst_segment_settling_time_s',
    'mean_segment_settling_time_s', 'rms_position_error_m', 'steady_rms_position_error_m',
    'final_position_error_m', 'final_heading_error_rad', 'chattering_rms_u1_m_s2',
    'chattering_rms_u2_rad_s2', 'u_total_variation_per_s', 'control_effort', 'finite',
    'diverged_at_s',
)
# per-segment lists, in the JSON beside the scalar keys (not printed in the text tables)
SEGMENT_KEYS = ('segment_starts_s', 'segment_reaching_times_s', 'segment_settling_times_s')

METRIC_UNITS = {
    'schema_version': '', 'control_period_s': 's', 'reach_band_s1': 'm/s',
    'reach_band_s2': 'rad/s', 'reaching_time_first_entry_s': 's',
    'worst_segment_reaching_time_s': 's', 'mean_segment_reaching_time_s': 's',
    'segments': '', 'segments_reached': '', 'last_band_entry_s': 's', 'posture_convergence_s': 's',
    'settling_time_s': 's', 'worst_segment_settling_time_s': 's',
    'mean_segment_settling_time_s': 's', 'rms_position_error_m': 'm',
    'steady_rms_position_error_m': 'm', 'final_position_error_m': 'm',
    'final_heading_error_rad': 'rad', 'chattering_rms_u1_m_s2': 'm/s^2',
    'chattering_rms_u2_rad_s2': 'rad/s^2', 'u_total_variation_per_s': 'm/s^3 + rad/s^3',
    'control_effort': '(m/s^2)^2 s + (rad/s^2)^2 s', 'finite': '', 'diverged_at_s': 's',
    'segment_starts_s': 's', 'segment_reaching_times_s': 's', 'segment_settling_times_s': 's',
}


class Metrics(TypedDict):
    """
    The metrics of one run: the keys of ``METRIC_KEYS`` then ``SEGMENT_KEYS``, in that order.

    Units in ``METRIC_UNITS``; None (JSON null) where a metric does not exist
    (never reached, a run that diverged, no sample).
    """

    schema_version: int
    control_period_s: float | None
    reach_band_s1: float | None
    reach_band_s2: float | None
    reaching_time_first_entry_s: float | None
    worst_segment_reaching_time_s: float | None
    mean_segment_reaching_time_s: float | None
    segments: int
    segments_reached: int
    last_band_entry_s: float | None
    posture_convergence_s: float | None
    settling_time_s: float | None
    worst_segment_settling_time_s: float | None
    mean_segment_settling_time_s: float | None
    rms_position_error_m: float | None
    steady_rms_position_error_m: float | None
    final_position_error_m: float | None
    final_heading_error_rad: float | None
    chattering_rms_u1_m_s2: float | None
    chattering_rms_u2_rad_s2: float | None
    u_total_variation_per_s: float | None
    control_effort: float | None
    finite: bool
    diverged_at_s: float | None
    segment_starts_s: list[float] | None
    segment_reaching_times_s: list[float | None] | None
    segment_settling_times_s: list[float | None] | None


SETTLE_POSITION = 0.05   # [m]
SETTLE_HEADING = 0.05    # [rad]
REACH_BAND_MIN = 0.05    # [m/s, rad/s] smallest band on |s1|, |s2|
REACH_BAND_MARGIN = 2.0  # band >= this times the switching band dt (k + l)
# k1, k2 [1/s^2], l1 [m/s^2], l2 [rad/s^2]: the ControllerParams defaults (section 4)
_DEFAULT_PARAMS = ControllerParams()
DEFAULT_GAINS = (_DEFAULT_PARAMS.k1, _DEFAULT_PARAMS.k2, _DEFAULT_PARAMS.l1, _DEFAULT_PARAMS.l2)
# [s] a sample within this of a window edge is on the edge, inside (a bag's t = stamp / 1e9
# and a simulation's k dt differ by rounding: a tie must not be decided by it)
TIME_TIE = 1e-9
CHATTER_WINDOW = 0.1     # [s] width T of the moving average of the high-pass
JUMP_TOL = 1e-3          # [m/s, rad/s] a reference velocity change beyond a dt is a jump


def _weights(t: np.ndarray) -> np.ndarray:
    """Hold durations of each sample; the last sample gets the median step."""
    if len(t) < 2:
        return np.ones(len(t))
    dt = np.diff(t)
    return np.append(dt, np.median(dt))


def control_period(t: Any) -> float | None:
    """Median sample step [s] (the control period of a run); None with fewer than 2 samples."""
    t = np.asarray(t, dtype=float)
    # rounded to 12 digits: the median of float steps is k dt up to rounding
    return float(f'{np.median(np.diff(t)):.12g}') if len(t) > 1 else None


def reach_band(dt: float, gains: Sequence[float] = DEFAULT_GAINS) -> tuple[float, float]:
    """
    Band ``(eps1 [m/s], eps2 [rad/s])`` of the reaching time for control period ``dt`` [s].

    ``eps_i = max(REACH_BAND_MIN, REACH_BAND_MARGIN dt (k_i + l_i))`` with
    ``gains = (k1, k2, l1, l2)``: twice the switching band of a law applied
    every dt, and never below 0.05.
    """
    if not (math.isfinite(dt) and dt > 0.0):
        msg = f'reach_band: dt must be a finite number > 0 [s], got {dt!r}'
        raise ValueError(msg)  # programming error: the caller's run period
    if len(gains) != 4 or not all(math.isfinite(g) and g >= 0.0 for g in gains):
        msg = f'reach_band: gains must be four finite numbers >= 0 (k1, k2, l1, l2), got {gains!r}'
        raise ValueError(msg)  # programming error: the caller's checked gains
    k1, k2, l1, l2 = (float(g) for g in gains)
    return (max(REACH_BAND_MIN, REACH_BAND_MARGIN * dt * (k1 + l1)),
            max(REACH_BAND_MIN, REACH_BAND_MARGIN * dt * (k2 + l2)))


def first_time(t: np.ndarray, ok: np.ndarray) -> float | None:
    """First sample time at which ``ok`` holds; None if never."""
    idx = np.flatnonzero(ok)
    return float(t[idx[0]]) if len(idx) else None


def _first_time_after_which(t: np.ndarray, ok: np.ndarray) -> float | None:
    """First sample time after which ``ok`` holds to the end; None if the last sample fails."""
    if len(t) == 0 or not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    if len(bad) == 0:
        return float(t[0])
    return float(t[bad[-1] + 1])


def _in_band(s1: np.ndarray, s2: np.ndarray, band: tuple[float, float]) -> np.ndarray:
    return cast(np.ndarray, (np.abs(s1) <= band[0]) & (np.abs(s2) <= band[1]))


def reaching_time(t: np.ndarray, s1: np.ndarray, s2: np.ndarray,
                  band: tuple[float, float] = (REACH_BAND_MIN, REACH_BAND_MIN)) -> float | None:
    """
    Reaching time [s]: the FIRST time |s1| <= eps1 and |s2| <= eps2, from the first sample.

    None if the surfaces never enter the band.
    """
    r = first_time(t, _in_band(s1, s2, band))
    return None if r is None else r - float(t[0])


def last_entry_time(t: np.ndarray, s1: np.ndarray, s2: np.ndarray,
                    band: tuple[float, float] = (REACH_BAND_MIN, REACH_BAND_MIN)) -> float | None:
    """
    Last entry into the band [s]: the time after which both surfaces stay inside it.

    (Schema 1 called this ``reaching_time_s``.) None if outside at the end.
    """
    r = _first_time_after_which(t, _in_band(s1, s2, band))
    return None if r is None else r - float(t[0])


def settling_time(t: np.ndarray, pos_err: np.ndarray, head_err: np.ndarray,
                  pos_tol: float = SETTLE_POSITION,
                  head_tol: float = SETTLE_HEADING) -> float | None:
    """
    Settling time [s]: first time after which position error < 0.05 m and |th_e| < 0.05 rad.

    For the rest of the samples given; None (null) if never.
    """
    ok = (pos_err < pos_tol) & (np.abs(head_err) < head_tol)
    r = _first_time_after_which(t, ok)
    return None if r is None else r - float(t[0])


def segment_starts(t: np.ndarray, ref: np.ndarray | None) -> list[float]:
    """
    Start times [s] of the segments of a piecewise reference: ``t[0]`` and every velocity jump.

    ``ref`` (K, 8) in :class:`~smc_tracker.core.references.Reference` field
    order (t, x, y, theta, v, w, a, alpha). A jump between samples k-1 and k is
    a change of v_r or w_r that its acceleration does not explain by more
    than ``JUMP_TOL``; the segment starts at ``t[k]``. No ``ref``: one segment.
    """
    if len(t) == 0:
        return []
    if ref is None or len(ref) < 2:
        return [float(t[0])]
    ref = np.asarray(ref, dtype=float)[:len(t)]
    dtk = np.diff(t[:len(ref)])
    out = [float(t[0])]
    for col, acc in ((4, 6), (5, 7)):
        pred = 0.5 * (ref[:-1, acc] + ref[1:, acc]) * dtk
        jump = np.abs(np.diff(ref[:, col]) - pred) > JUMP_TOL
        out += [float(t[k + 1]) for k in np.flatnonzero(jump)]
    return sorted(set(out))


def rms(t: np.ndarray, x: np.ndarray) -> float:
    """Time-weighted root mean square of ``x``."""
    w = _weights(t)
    return float(math.sqrt(np.sum(w * x * x) / np.sum(w))) if len(t) else math.nan


def _trapezoid_integral(t: np.ndarray, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Integral from t[0] to ``tau`` of x linearly interpolated between samples (tau clipped)."""
    tau = np.clip(tau, t[0], t[-1])
    h = np.diff(t)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * h * (x[:-1] + x[1:]))])
    j = np.clip(np.searchsorted(t, tau, side='right') - 1, 0, len(t) - 2)
    d = tau - t[j]
    slope = (x[j + 1] - x[j]) / h[j]
    return cast(np.ndarray, cum[j] + x[j] * d + 0.5 * slope * d * d)


def moving_average(t: np.ndarray, x: np.ndarray, window: float = CHATTER_WINDOW) -> np.ndarray:
    """
    Centred moving average over ``window`` [s] of x linearly interpolated, at every sample.

    The mean of the interpolated signal over [t[k] - T/2, t[k] + T/2], clipped
    to the record. A line is its own average; a sequence that alternates
    every step averages to 0 when T is an even number of steps.
    """
    if len(t) < 2:
        return np.array(x, dtype=float)
    lo = np.clip(t - 0.5 * window, t[0], t[-1])
    hi = np.clip(t + 0.5 * window, t[0], t[-1])
    return cast(np.ndarray,
                (_trapezoid_integral(t, x, hi) - _trapezoid_integral(t, x, lo)) / (hi - lo))


def chattering_rms(t: np.ndarray, u: np.ndarray, window_mask: np.ndarray,
                   width: float = CHATTER_WINDOW) -> float | None:
    """
    RMS, over the samples of ``window_mask``, of ``u - moving_average(u, width)``.

    In the units of ``u``. None if the mask selects no sample.
    """
    if not window_mask.any():
        return None
    hp = u - moving_average(t, u, width)
    w = _weights(t)[window_mask]
    return float(math.sqrt(np.sum(w * hp[window_mask] ** 2) / np.sum(w)))


def total_variation_rate(t: np.ndarray, u1: np.ndarray, u2: np.ndarray) -> float:
    """
    Total variation of u per second of run (schema 1's ``chattering_index``).

    (sum |u1[k+1] - u1[k]| + sum |u2[k+1] - u2[k]|) / (t_end - t_start), in
    [m/s^3 + rad/s^3]. A term that switches sign every step scores ~2 |u| / dt:
    it depends on the control period, so it is no chattering measure across rates.
    """
    span = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    if span <= 0.0:
        return 0.0
    return float((np.sum(np.abs(np.diff(u1))) + np.sum(np.abs(np.diff(u2)))) / span)


def control_effort(t: np.ndarray, u1: np.ndarray, u2: np.ndarray) -> float:
    """Control effort: time integral of u1^2 + u2^2 over the run [(m/s^2)^2 s + (rad/s^2)^2 s]."""
    return float(np.sum(_weights(t) * (u1 * u1 + u2 * u2)))


def _worst_mean(vals: list[float | None]) -> tuple[float | None, float | None]:
    """Largest and mean; both None if a value is None (a segment that never got there)."""
    if not vals or any(v is None for v in vals):
        return None, None
    a = [float(v) for v in vals if v is not None]
    return max(a), float(np.mean(a))


def compute_metrics(t: Any, xe: Any, ye: Any, the: Any, s1: Any, s2: Any, u1: Any, u2: Any,
                    diverged_at: float | None = None, ref: Any = None,
                    gains: Sequence[float] = DEFAULT_GAINS) -> Metrics:
    """
    All metrics of one run, keyed as in ``smc-tracker simulate --json``.

    ``ref`` (optional, (K, 8) Reference rows at the same samples) gives the
    segments; ``gains`` (k1, k2, l1, l2) the reaching band. A run that diverged
    is measured up to its last finite sample; ``finite`` is then false and
    ``diverged_at_s`` the time of the first non-finite value; the times that
    precede a divergence (first band entry, posture convergence) are still
    reported, those that need the whole run are None.
    """
    arrs = [np.asarray(a, dtype=float) for a in (t, xe, ye, the, s1, s2, u1, u2)]
    n = min(len(a) for a in arrs)
    t, xe, ye, the, s1, s2, u1, u2 = (a[:n] for a in arrs)
    refa = None if ref is None else np.asarray(ref, dtype=float)[:n]
    fin = np.isfinite(xe) & np.isfinite(ye) & np.isfinite(the) & np.isfinite(s1) \
        & np.isfinite(s2) & np.isfinite(u1) & np.isfinite(u2)
    finite = bool(fin.all()) and (diverged_at is None or math.isnan(diverged_at))
    period = control_period(t)
    if not fin.all():
        cut = int(np.argmin(fin))
        if diverged_at is None or math.isnan(diverged_at):
            diverged_at = float(t[cut])
        t, xe, ye, the, s1, s2, u1, u2 = (a[:cut] for a in (t, xe, ye, the, s1, s2, u1, u2))
        refa = None if refa is None else refa[:cut]
    # every key, in the order of METRIC_KEYS + SEGMENT_KEYS (the JSON's order)
    out: Metrics = {
        'schema_version': SCHEMA_VERSION, 'control_period_s': period, 'reach_band_s1': None,
        'reach_band_s2': None, 'reaching_time_first_entry_s': None,
        'worst_segment_reaching_time_s': None, 'mean_segment_reaching_time_s': None,
        'segments': 0, 'segments_reached': 0, 'last_band_entry_s': None,
        'posture_convergence_s': None, 'settling_time_s': None,
        'worst_segment_settling_time_s': None, 'mean_segment_settling_time_s': None,
        'rms_position_error_m': None, 'steady_rms_position_error_m': None,
        'final_position_error_m': None, 'final_heading_error_rad': None,
        'chattering_rms_u1_m_s2': None, 'chattering_rms_u2_rad_s2': None,
        'u_total_variation_per_s': None, 'control_effort': None, 'finite': finite,
        'diverged_at_s': None if finite else diverged_at, 'segment_starts_s': None,
        'segment_reaching_times_s': None, 'segment_settling_times_s': None,
    }
    if period is not None:
        band = reach_band(period, gains)
        out['reach_band_s1'], out['reach_band_s2'] = band
    else:
        band = (REACH_BAND_MIN, REACH_BAND_MIN)
    if len(t) == 0:
        return out
    pe = np.hypot(xe, ye)
    ok_pose = (pe < SETTLE_POSITION) & (np.abs(the) < SETTLE_HEADING)
    inb = _in_band(s1, s2, band)
    starts = segment_starts(t, refa)
    ends = starts[1:] + [math.inf]
    reach: list[float | None] = []
    settle: list[float | None] = []
    slide = np.zeros(len(t), dtype=bool)
    half_w = 0.5 * CHATTER_WINDOW
    for a, b in zip(starts, ends):
        seg = (t >= a) & (t < b)
        ts = t[seg]
        r = first_time(ts, inb[seg])
        reach.append(None if r is None else r - a)
        st = _first_time_after_which(ts, ok_pose[seg])
        settle.append(None if st is None else st - a)
        if r is not None:
            slide |= (seg & (t >= r + half_w - TIME_TIE)
                      & (t < min(b, float(t[-1])) - half_w - TIME_TIE))
    pc = first_time(t, ok_pose)
    out.update({
        'reaching_time_first_entry_s': reach[0],
        'segments': len(starts),
        'segments_reached': sum(1 for r in reach if r is not None),
        'segment_starts_s': starts,
        'segment_reaching_times_s': reach,
        'posture_convergence_s': None if pc is None else pc - float(t[0]),
        'rms_position_error_m': rms(t, pe),
        'final_position_error_m': float(pe[-1]),
        'final_heading_error_rad': float(abs(the[-1])),
        'u_total_variation_per_s': total_variation_rate(t, u1, u2),
        'control_effort': control_effort(t, u1, u2),
    })
    if not finite:
        return out
    half = t >= t[0] + 0.5 * (t[-1] - t[0])
    out['worst_segment_reaching_time_s'], out['mean_segment_reaching_time_s'] = \
        _worst_mean(reach)
    out['worst_segment_settling_time_s'], out['mean_segment_settling_time_s'] = \
        _worst_mean(settle)
    out.update({
        'segment_settling_times_s': settle,
        'last_band_entry_s': last_entry_time(t, s1, s2, band),
        'settling_time_s': settling_time(t, pe, the),
        'steady_rms_position_error_m': rms(t[half], pe[half]),
        'chattering_rms_u1_m_s2': chattering_rms(t, u1, slide),
        'chattering_rms_u2_rad_s2': chattering_rms(t, u2, slide),
    })
    return out


def _gains(params: Any) -> tuple[float, float, float, float]:
    if params is None:
        return DEFAULT_GAINS
    return (float(params.k1), float(params.k2), float(params.l1), float(params.l2))


def metrics_of_run(run: RunRecord, params: Any = None) -> Metrics:
    """
    Metrics of one run (a simulation's :meth:`SimResult.run`, or a bag's ``as_sim_run``).

    Measured at its control steps (:attr:`RunRecord.step_t`), with its
    reference rows for the segments. ``params`` (a ControllerParams,
    optional) gives the gains of the reaching band; default: the section 4
    gains.
    """
    sig = run.signal
    return compute_metrics(run.step_t, sig('xe'), sig('ye'), sig('the'), sig('s1'), sig('s2'),
                           sig('u1'), sig('u2'), run.diverged_at, ref=run.ref,
                           gains=_gains(params))
