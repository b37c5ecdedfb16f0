"""
What the experiment measures: the per-run metrics its claims need and their statistics over seeds.

:func:`extra_metrics` adds to :mod:`smc_tracker.core.metrics` what the
paper's claims need (:data:`EXTRA_KEYS`); :class:`ConditionResult` holds the
metrics of one condition, limit setting and disturbance; :func:`summarise`
and :class:`Stat` reduce a metric over the seeds, and the verdict helpers
(:func:`_larger`, :func:`_time_verdict`) compare those reductions.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Sequence, TypedDict

import numpy as np

from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.metrics import Metrics, rms, SETTLE_POSITION
from smc_tracker.core.records import RunRecord
from smc_tracker.core.references import PiecewiseVelocity

__all__ = ['EXTRA_KEYS', 'ExtraMetrics', 'RunMetrics', 'extra_metrics', 'position_bound',
           'summarise', 'Stat', 'ConditionResult', 'BEFORE_DIVERGENCE']

EXTRA_KEYS = ('steady_rms_heading_error_rad', 'xe_at_reach_m', 'sign_law_reach_s',
              'posture_bound_s')


class ExtraMetrics(TypedDict):
    """What the paper's claims need beyond ``METRIC_KEYS`` (:func:`extra_metrics`): EXTRA_KEYS."""

    steady_rms_heading_error_rad: float | None   # [rad]
    xe_at_reach_m: float | None                  # [m]
    sign_law_reach_s: float | None               # [s]
    posture_bound_s: float | None                # [s]


class RunMetrics(Metrics, ExtraMetrics):
    """The metrics of one run of the report: ``core.metrics`` then :class:`ExtraMetrics`."""


_FMT_UNITS = {
    'reaching_time_first_entry_s': 's', 'worst_segment_reaching_time_s': 's',
    'mean_segment_reaching_time_s': 's', 'last_band_entry_s': 's',
    'posture_convergence_s': 's', 'settling_time_s': 's', 'worst_segment_settling_time_s': 's',
    'rms_position_error_m': 'm', 'steady_rms_position_error_m': 'm',
    'final_position_error_m': 'm', 'final_heading_error_rad': 'rad',
    'chattering_rms_u1_m_s2': 'm/s^2', 'chattering_rms_u2_rad_s2': 'rad/s^2',
    'u_total_variation_per_s': 'u/s', 'control_effort': 'u^2 s',
    'steady_rms_heading_error_rad': 'rad', 'xe_at_reach_m': 'm', 'sign_law_reach_s': 's',
    'posture_bound_s': 's',
}


def _finite_prefix(run: RunRecord) -> int:
    xe, ye, the = (run.signal(k) for k in ('xe', 'ye', 'the'))
    s1, s2 = run.signal('s1'), run.signal('s2')
    fin = np.isfinite(xe) & np.isfinite(ye) & np.isfinite(the) & np.isfinite(s1) \
        & np.isfinite(s2)
    return int(np.argmin(fin)) if not fin.all() else len(xe)


def extra_metrics(run: RunRecord, metrics: Metrics,
                  params: ControllerParams | None) -> ExtraMetrics:
    """
    Compute what the paper's claims need beyond ``METRIC_KEYS`` (up to a divergence).

    ``steady_rms_heading_error_rad``: RMS of theta_e over the second half of
    the run. ``xe_at_reach_m``: |x_e| at the first entry of S into the band.
    ``sign_law_reach_s``: max_i |s_i(0)| / (k_i + l_i), the reaching time (19)
    of the sign law (18) (for the other laws an upper bound while
    R(S) >= 1). ``posture_bound_s``: the earliest posture convergence
    possible after the first entry t_r: xe_dot = -lambda1 x_e + s1, so with
    m = max |s1| from t_r to the posture convergence (to the end if none),
    |x_e| < 0.05 m needs t >= t_r + ln((|x_e(t_r)| + m / lambda1) /
    (0.05 + m / lambda1)) / lambda1 (m ~ eps while S stays in the band).
    """
    n = _finite_prefix(run)
    out: ExtraMetrics = {'steady_rms_heading_error_rad': None, 'xe_at_reach_m': None,
                         'sign_law_reach_s': None, 'posture_bound_s': None}
    if n == 0:
        return out
    t = run.step_t[:n]
    the = run.signal('the')[:n]
    half = t >= t[0] + 0.5 * (t[-1] - t[0])
    out['steady_rms_heading_error_rad'] = rms(t[half], the[half])
    if params is None or params.controller == 'kanayama':
        return out
    s1_0, s2_0 = float(run.signal('s1')[0]), float(run.signal('s2')[0])
    out['sign_law_reach_s'] = max(abs(s1_0) / (params.k1 + params.l1),
                                  abs(s2_0) / (params.k2 + params.l2))
    tr = metrics['reaching_time_first_entry_s']
    if tr is not None:
        k = int(np.searchsorted(t, t[0] + tr - 1e-9))
        xe_r = abs(float(run.signal('xe')[min(k, n - 1)]))
        out['xe_at_reach_m'] = xe_r
        lam = float(params.lambda1)
        # m = max |s1| from the first entry to the posture convergence (or the end): the
        # bound then holds for the run as it went, in the band or not
        pc = metrics['posture_convergence_s']
        k_end = n if pc is None else int(np.searchsorted(t, t[0] + pc - 1e-9))   # [t_r, t_pc)
        m = float(np.max(np.abs(run.signal('s1')[k:max(k + 1, min(k_end, n))])))
        out['posture_bound_s'] = tr + max(0.0, math.log((xe_r + m / lam)
                                                        / (SETTLE_POSITION + m / lam))) / lam
    return out


def position_bound(traj: PiecewiseVelocity, v_max: float, t_end: float,
                   start: tuple[float, float] = (0.0, 0.0)) -> float:
    """
    Smallest position error [m] possible on [0, t_end] for a robot of speed <= v_max [m/s].

    |p_r(t) - p(t)| >= |p_r(t) - p(0)| - v_max t; the minimum over t of the
    right-hand side, sampled every ms (the reference is exact at each sample).
    """
    ts = np.arange(0.0, t_end + 1e-12, 1e-3)
    pts = np.array([[traj.sample(float(x)).x, traj.sample(float(x)).y] for x in ts])
    gap = np.hypot(pts[:, 0] - start[0], pts[:, 1] - start[1]) - v_max * ts
    return float(max(0.0, gap.min()))


def _clean(v: Any) -> float | None:
    if v is None or isinstance(v, bool):
        return None
    v = float(v)
    return v if math.isfinite(v) else None


# metrics reported for a diverged run too (they are measured before the divergence)
BEFORE_DIVERGENCE = ('finite', 'diverged_at_s', 'reaching_time_first_entry_s',
                     'posture_convergence_s', 'xe_at_reach_m', 'sign_law_reach_s',
                     'posture_bound_s')


def _values(metrics: Sequence[RunMetrics], key: str) -> list[float]:
    """Finite values of ``key``; runs that diverged count only for BEFORE_DIVERGENCE keys."""
    use = [m for m in metrics if m['finite'] or key in BEFORE_DIVERGENCE]
    return [x for x in (_clean(m.get(key)) for m in use) if x is not None]


def summarise(metrics: Sequence[RunMetrics], key: str) -> str:
    """Format 'mean ± sd' over the runs where ``key`` exists, with (n/N) if partial."""
    n = len(metrics)
    if key == 'finite':
        k = sum(1 for m in metrics if m['finite'])
        return f'{k}/{n}'
    vals = _values(metrics, key)
    if not vals:
        return '—'
    a = np.asarray(vals)
    if key == 'diverged_at_s':
        return f'{a.min():.3f}–{a.max():.3f} ({len(a)}/{n})'
    txt = f'{_num(a.mean())} ± {_num(a.std(ddof=1) if len(a) > 1 else 0.0)}'
    if len(a) < n:
        txt += f' ({len(a)}/{n})'
    return txt


def _num(x: float) -> str:
    ax = abs(x)
    if ax == 0.0:
        return '0'
    if ax >= 1e5 or ax < 1e-3:
        return f'{x:.2e}'
    if ax >= 100:
        return f'{x:.0f}'
    if ax >= 10:
        return f'{x:.1f}'
    return f'{x:.3g}'


@dataclass
class ConditionResult:
    """Metrics and the seed-0 runs of one condition, limit setting and disturbance."""

    condition: str
    limits_name: str
    disturbance: str
    metrics: dict[str, list[RunMetrics]]   # case key -> one per seed
    runs0: dict[str, RunRecord]            # case key -> the seed-0 run
    wall_s: float


@dataclass(frozen=True)
class Stat:
    """Mean, sample standard deviation, range and count of a metric over the seeds."""

    mean: float
    sd: float
    lo: float
    hi: float
    n: int
    of: int

    @property
    def se(self) -> float:
        """Return the standard error of the mean."""
        return self.sd / math.sqrt(self.n) if self.n > 1 else 0.0

    def text(self, unit: str = '') -> str:
        """Return 'mean ± sd unit (range lo–hi, n/N)'."""
        rng = f', range {_num(self.lo)}–{_num(self.hi)}' if self.n > 1 else ''
        part = f', {self.n}/{self.of} runs' if self.n < self.of else ''
        return f'{_num(self.mean)} ± {_num(self.sd)}{unit}{rng}{part}'


def _stat(res: ConditionResult, case: str, key: str) -> Stat | None:
    vals = _values(res.metrics[case], key)
    if not vals:
        return None
    a = np.asarray(vals)
    return Stat(float(a.mean()), float(a.std(ddof=1)) if len(a) > 1 else 0.0,
                float(a.min()), float(a.max()), len(a), len(res.metrics[case]))


def _divergence(res: ConditionResult, case: str) -> str:
    """'' if every run stayed finite, else 'k/N diverged (t = a–b s)'."""
    ms = res.metrics[case]
    div = [float(d) for m in ms if not m['finite'] and (d := m['diverged_at_s']) is not None]
    if not div:
        return ''
    return f'{len(div)}/{len(ms)} diverged (t = {min(div):.2f}–{max(div):.2f} s)'


def _fmt(x: float | None, unit: str = '') -> str:
    return 'none' if x is None else f'{_num(x)}{unit}'


def _larger(a: Stat | None, b: Stat | None) -> str:
    """Compare two means by their standard errors: 'larger', 'smaller' or 'indistinguishable'."""
    if a is None or b is None:
        return 'not measurable'
    gap = a.mean - b.mean
    se = math.sqrt(a.se ** 2 + b.se ** 2)
    if abs(gap) <= 2.0 * se or gap == 0.0:
        return 'indistinguishable'
    return 'larger' if gap > 0 else 'smaller'


def _time_verdict(paper: float, st: Stat | None, what: str) -> str:
    """Words for a measured time against the paper's 'about X s'."""
    if st is None:
        return f'ours: never ({what} not reached in any run)'
    if st.lo <= paper <= st.hi:
        return (f"consistent: the paper's {paper:g} s lies in our range over the seeds "
                f'({_num(st.lo)}–{_num(st.hi)} s)')
    side = 'earlier' if st.hi < paper else 'later'
    return (f'differs: ours is {side} ({_num(st.mean)} s, range {_num(st.lo)}–{_num(st.hi)} '
            f's, against {paper:g} s)')
