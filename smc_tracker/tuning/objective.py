"""
The objective of a tune: what is measured on each run, how runs are combined.

Per run (one candidate, one trajectory, one disturbance seed, one start), the
terms below are measured by :func:`run_terms`, the one place that reads
``smc_tracker.core.metrics`` (so a new chattering measure there is taken up
by changing :func:`chattering_measure` only). The run's cost is the weighted
sum of the terms, each divided by its nominal scale (so a weight of 1 means
"one scale unit of this term costs 1")::

    J_run = sum_i  w_i * m_i / s_i

A run is **infeasible** (not just penalised) when it diverges (a non-finite
value), when the robot's speed breaks a velocity limit by more than 5 %, or
when the final position error exceeds ``max_final_error`` (the robot lost the
reference). A candidate with any infeasible run is infeasible: it never
becomes the best, and the optimiser ranks it behind every feasible candidate.

Robust aggregation: per trajectory, the runs over seeds x starts are combined
by ``aggregate`` (``worst``: the maximum, the default; ``mean``; or a
quantile ``q`` in (0, 1)); the candidate's objective is the mean of that over
the trajectories.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Mapping

import numpy as np

from smc_tracker.core import metrics as core_metrics
from smc_tracker.core.limits import SAT_TAU, SAT_V, SAT_VDOT, SAT_W, SAT_WDOT
from smc_tracker.core.metrics import control_effort, rms
from smc_tracker.errors import BadInputError

# the chattering measure of core.metrics in force: the period-independent RMS of the
# high-pass-filtered command where the core has it, else schema 1's total
# variation per second (which scales as 1/dt: a tune at one rate only)
if hasattr(core_metrics, 'chattering_rms'):
    CHATTERING_MEASURE = 'chattering_rms'
    _CHATTER = (1.0, 'm/s^2 + rad/s^2',
                'RMS of u - (its 0.1 s moving average), u1 plus u2 (core.metrics.chattering_rms)')
else:
    CHATTERING_MEASURE = 'chattering_index'
    _CHATTER = (150.0, 'm/s^3 + rad/s^3',   # ~ 1 m/s^2 of the RMS measure at 100 Hz
                'total variation of u per second (core.metrics.chattering_index)')

__all__ = ['TERMS', 'CHATTERING_MEASURE', 'Weights', 'run_terms', 'run_terms_rows',
           'chattering_measure', 'run_cost',
           'aggregate_runs', 'parse_aggregate', 'LIMIT_BITS', 'VELOCITY_TOLERANCE']

# term: (nominal scale, unit, description)
TERMS: dict[str, tuple[float, str, str]] = {
    'steady_position': (0.001, 'm', 'RMS position error over the second half of the run'),
    'transient_position': (0.1, 'm', 'RMS position error over the whole run'),
    'steady_heading': (0.01, 'rad', 'RMS heading error over the second half'),
    'transient_heading': (0.1, 'rad', 'RMS heading error over the whole run'),
    'chattering': _CHATTER,
    'effort': (10.0, '(m/s^2)^2 + (rad/s^2)^2', 'control effort per second of run'),
    'saturation': (0.1, '1', 'fraction of the run with an actuator limit active'),
}
DEFAULT_WEIGHTS: dict[str, float] = {
    'steady_position': 1.0, 'transient_position': 0.3, 'steady_heading': 0.3,
    'transient_heading': 0.1, 'chattering': 0.3, 'effort': 0.05, 'saturation': 0.2,
}
LIMIT_BITS = SAT_V | SAT_W | SAT_VDOT | SAT_WDOT | SAT_TAU   # the actuator limits (not SAT_DET)
VELOCITY_TOLERANCE = 0.05   # a speed above (1 + this) x v_max or w_max breaks the limit


@dataclass(frozen=True)
class Weights:
    """Weights w_i of the terms (dimensionless; the scales carry the units)."""

    values: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_WEIGHTS))

    @classmethod
    def parse(cls, items: list[str] | None) -> Weights:
        """``NAME=VALUE`` items over the defaults; BadInputError naming a bad one."""
        vals = dict(DEFAULT_WEIGHTS)
        for item in items or []:
            name, sep, val = item.partition('=')
            name = name.strip()
            if not sep or name not in TERMS:
                msg = (f'--weight must be NAME=VALUE with NAME one of {", ".join(TERMS)}, '
                       f'got {item!r}')
                raise BadInputError(msg)
            try:
                w = float(val)
            except ValueError:
                msg = f'--weight {item!r}: VALUE must be a number'
                raise BadInputError(msg) from None
            if not (math.isfinite(w) and w >= 0.0):
                msg = f'--weight {item!r}: VALUE must be a finite number >= 0'
                raise BadInputError(msg)
            vals[name] = w
        if not any(v > 0.0 for v in vals.values()):
            msg = '--weight: at least one weight must be > 0'
            raise BadInputError(msg)
        return cls(vals)

    def formula(self) -> str:
        """Return the objective as text, with the weights and scales."""
        parts = [f'{self.values[k]:g} * {k} / ({s:g} [{u}])' for k, (s, u, _) in TERMS.items()
                 if self.values[k] > 0.0]
        return 'J_run = ' + ' + '.join(parts)


def chattering_measure(t: np.ndarray, u1: np.ndarray, u2: np.ndarray) -> float:
    """
    Chattering of the control u = (u1, u2), the package's measure (core.metrics).

    With ``chattering_rms``: over the whole run less half a filter window at
    each end (the reaching phase counts: chattering while reaching is
    chattering too).
    """
    if CHATTERING_MEASURE == 'chattering_rms':
        width = float(getattr(core_metrics, 'CHATTER_WINDOW', 0.1))   # [s]
        mask = (t >= t[0] + 0.5 * width) & (t <= t[-1] - 0.5 * width)
        c1 = core_metrics.chattering_rms(t, u1, mask, width)
        c2 = core_metrics.chattering_rms(t, u2, mask, width)
        return float((c1 or 0.0) + (c2 or 0.0))
    return float(core_metrics.chattering_index(t, u1, u2))  # type: ignore[attr-defined]


def run_terms(t: np.ndarray, xe: np.ndarray, ye: np.ndarray, the: np.ndarray,
              u1: np.ndarray, u2: np.ndarray, saturation: np.ndarray, v: np.ndarray,
              w: np.ndarray, v_max: float, w_max: float,
              max_final_error: float) -> dict[str, Any]:
    """
    Terms and feasibility of one run, from its control-step samples.

    ``t`` (K,) [s] the control step times, the signals at those steps,
    ``v``, ``w`` (K,) the robot's speeds [m/s, rad/s]; ``v_max``, ``w_max``
    the limits (0 = none). Returns the TERMS plus ``feasible`` and ``reason``.
    """
    out: dict[str, Any] = dict.fromkeys(TERMS, math.nan)
    arrs = (xe, ye, the, u1, u2, v, w)
    if len(t) < 2 or not all(np.isfinite(a).all() for a in arrs):
        out.update(feasible=False, reason='diverged')
        return out
    pe = np.hypot(xe, ye)
    half = t >= t[0] + 0.5 * (t[-1] - t[0])
    span = float(t[-1] - t[0])
    out.update({
        'steady_position': rms(t[half], pe[half]),
        'transient_position': rms(t, pe),
        'steady_heading': rms(t[half], the[half]),
        'transient_heading': rms(t, the),
        'chattering': chattering_measure(t, u1, u2),
        'effort': control_effort(t, u1, u2) / span if span > 0.0 else 0.0,
        'saturation': float(np.mean((np.asarray(saturation).astype(np.int64) & LIMIT_BITS) != 0)),
    })
    reason = ''
    if v_max > 0.0 and float(np.max(np.abs(v))) > (1.0 + VELOCITY_TOLERANCE) * v_max:
        reason = f'|v| {float(np.max(np.abs(v))):.3g} m/s > v_max {v_max:g}'
    elif w_max > 0.0 and float(np.max(np.abs(w))) > (1.0 + VELOCITY_TOLERANCE) * w_max:
        reason = f'|w| {float(np.max(np.abs(w))):.3g} rad/s > w_max {w_max:g}'
    elif float(pe[-1]) > max_final_error:
        reason = f'final position error {float(pe[-1]):.3g} m > {max_final_error:g} m'
    out.update(feasible=not reason, reason=reason or None)
    return out


def _weights_of(t: np.ndarray) -> np.ndarray:
    """Hold durations of the samples: core.metrics' sample weights (the last gets the median)."""
    return core_metrics._weights(t)


def _rms_rows(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """core.metrics.rms of every row of ``x`` (R, K) sampled at ``t`` (K,)."""
    w = _weights_of(t)
    x = np.ascontiguousarray(x)   # a row sum is then the 1-D (pairwise) sum of run_terms
    return np.sqrt(np.sum(w * x * x, axis=1) / np.sum(w))


def _integral_rows(t: np.ndarray, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """core.metrics._trapezoid_integral of every row of ``x`` (R, K) (the same arithmetic)."""
    tau = np.clip(tau, t[0], t[-1])
    h = np.diff(t)
    cum = np.concatenate([np.zeros((x.shape[0], 1)),
                          np.cumsum(0.5 * h * (x[:, :-1] + x[:, 1:]), axis=1)], axis=1)
    j = np.clip(np.searchsorted(t, tau, side='right') - 1, 0, len(t) - 2)
    d = tau - t[j]
    slope = (x[:, j + 1] - x[:, j]) / h[j]
    return cum[:, j] + x[:, j] * d + 0.5 * slope * d * d


def _chattering_rows(t: np.ndarray, u: np.ndarray, width: float) -> np.ndarray:
    """core.metrics.chattering_rms of every row over the mask of chattering_measure (0 if none)."""
    mask = (t >= t[0] + 0.5 * width) & (t <= t[-1] - 0.5 * width)
    if not mask.any():
        return np.zeros(u.shape[0])
    lo = np.clip(t - 0.5 * width, t[0], t[-1])
    hi = np.clip(t + 0.5 * width, t[0], t[-1])
    hp = u - (_integral_rows(t, u, hi) - _integral_rows(t, u, lo)) / (hi - lo)
    w = _weights_of(t)[mask]
    return np.sqrt(np.sum(w * np.ascontiguousarray(hp[:, mask]) ** 2, axis=1) / np.sum(w))


def run_terms_rows(t: np.ndarray, xe: np.ndarray, ye: np.ndarray, the: np.ndarray,
                   u1: np.ndarray, u2: np.ndarray, saturation: np.ndarray, v: np.ndarray,
                   w: np.ndarray, v_max: float, w_max: float,
                   max_final_error: float) -> list[dict[str, Any]]:
    """
    :func:`run_terms` of R runs at once: the signals are (R, K) arrays sampled at ``t`` (K,).

    The same arithmetic as run_terms (core.metrics' formulas, row by row), a
    numpy call per term instead of per run and term; a test checks that
    every value equals run_terms' exactly. Falls back to run_terms per row
    on a core without ``chattering_rms`` or with fewer than 2 samples.
    """
    arrs = [np.asarray(a, dtype=float) for a in (xe, ye, the, u1, u2, v, w)]
    n_rows = arrs[0].shape[0]
    if CHATTERING_MEASURE != 'chattering_rms' or len(t) < 2 or n_rows == 0:
        return [run_terms(t, xe[i], ye[i], the[i], u1[i], u2[i], saturation[i], v[i], w[i],
                          v_max, w_max, max_final_error) for i in range(n_rows)]
    xe, ye, the, u1, u2, v, w = arrs
    finite = np.ones(n_rows, dtype=bool)
    for a in arrs:
        finite &= np.isfinite(a).all(axis=1)
    pe = np.hypot(xe, ye)
    half = t >= t[0] + 0.5 * (t[-1] - t[0])
    span = float(t[-1] - t[0])
    width = float(getattr(core_metrics, 'CHATTER_WINDOW', 0.1))
    th = t[half]
    cols = {
        'steady_position': _rms_rows(th, pe[:, half]),
        'transient_position': _rms_rows(t, pe),
        'steady_heading': _rms_rows(th, the[:, half]),
        'transient_heading': _rms_rows(t, the),
        'chattering': _chattering_rows(t, u1, width) + _chattering_rows(t, u2, width),
        'effort': (np.sum(_weights_of(t) * np.ascontiguousarray(u1 * u1 + u2 * u2), axis=1) / span
                   if span > 0.0 else np.zeros(n_rows)),
        'saturation': np.mean((np.asarray(saturation).astype(np.int64) & LIMIT_BITS) != 0,
                              axis=1),
    }
    v_top = np.max(np.abs(v), axis=1)
    w_top = np.max(np.abs(w), axis=1)
    out: list[dict[str, Any]] = []
    for i in range(n_rows):
        if not finite[i]:
            row: dict[str, Any] = dict.fromkeys(TERMS, math.nan)
            row.update(feasible=False, reason='diverged')
            out.append(row)
            continue
        row = {k: float(c[i]) for k, c in cols.items()}
        reason = ''
        if v_max > 0.0 and float(v_top[i]) > (1.0 + VELOCITY_TOLERANCE) * v_max:
            reason = f'|v| {float(v_top[i]):.3g} m/s > v_max {v_max:g}'
        elif w_max > 0.0 and float(w_top[i]) > (1.0 + VELOCITY_TOLERANCE) * w_max:
            reason = f'|w| {float(w_top[i]):.3g} rad/s > w_max {w_max:g}'
        elif float(pe[i, -1]) > max_final_error:
            reason = f'final position error {float(pe[i, -1]):.3g} m > {max_final_error:g} m'
        row.update(feasible=not reason, reason=reason or None)
        out.append(row)
    return out


def run_cost(terms: Mapping[str, Any], weights: Weights) -> float:
    """J_run of one run's terms (inf if the run is infeasible)."""
    if not terms['feasible']:
        return math.inf
    return float(sum(weights.values[k] * terms[k] / s for k, (s, _, _) in TERMS.items()
                     if weights.values[k] > 0.0))


def parse_aggregate(text: str) -> str | float:
    """``worst``, ``mean`` or a quantile in (0, 1)."""
    if text in ('worst', 'mean'):
        return text
    try:
        q = float(text)
    except ValueError:
        q = math.nan
    if not 0.0 < q < 1.0:
        msg = f'--aggregate must be worst, mean or a quantile in (0, 1), got {text!r}'
        raise BadInputError(msg)
    return q


def aggregate_runs(costs: np.ndarray, how: str | float) -> float:
    """Combine the J_run of the runs over seeds x starts of one trajectory."""
    c = np.asarray(costs, dtype=float)
    if not np.isfinite(c).all():
        return math.inf
    if how == 'worst':
        return float(np.max(c))
    if how == 'mean':
        return float(np.mean(c))
    return float(np.quantile(c, float(how)))
