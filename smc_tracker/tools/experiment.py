"""
``smc-tracker experiment``: the paper's section 4 as a report.

Condition 1 (reference at rest at [5, 3, pi/4]) and Condition 2 (the
'complicated line'), robot from [0, 0, 0], over N disturbance seeds, for the
reaching laws (18) sign, (20) power and (21) proposed of the regularised
``smc`` controller, the paper's surface gain lambda = 1 next to the package's
default 2 for law (21), the literal law ``smc-paper`` (the paper's gains and
lambda = 1, all three laws) and the baselines ``kanayama`` and ``smc-atan``.
Every condition runs with no actuator limits (the paper's setting) and with
the experiment's limits (``LimitParams.experiment()``: 2 g, an ideal robot,
more than the default robot's traction), and under two disturbances: the paper's
Gaussian N(0, 0.5) (unbounded, so Assumption 1 fails) and the same Gaussian
truncated to |f_i| <= 0.5 < l = 0.6 (Assumption 1 holds). One batched
:func:`~smc_tracker.core.simulate.simulate` call per condition, limit setting
and disturbance. Writes ``OUT/experiment.md`` (the paper's claims beside the
same quantities measured here, with a verdict argued from the numbers, then
tables of every metric) and ``OUT/figures/*.png`` (the paper's Figs. 3-9).
Metric definitions: :mod:`smc_tracker.core.metrics`; the paper's equations and
the bounds used in the verdicts: ``docs/paper.md``.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import datetime
import math
from pathlib import Path
import subprocess
import sys
import time
from typing import Any, Sequence, TypedDict

import numpy as np

from smc_tracker.core.controllers import ControllerParams, LimitParams
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.metrics import (CHATTER_WINDOW, METRIC_KEYS, Metrics, metrics_of_run,
                                      rms, SETTLE_HEADING, SETTLE_POSITION)
from smc_tracker.core.records import RunRecord
from smc_tracker.core.references import condition1, condition2, PiecewiseVelocity
from smc_tracker.core.simulate import RunSpec, simulate
from smc_tracker.errors import BadConfigError, BadInputError
from smc_tracker.params import controller_defaults

__all__ = ['CASES', 'Case', 'add_arguments', 'main', 'extra_metrics', 'ExtraMetrics',
           'RunMetrics', 'summarise',
           'run_experiment', 'run_ros_experiment', 'ros_run', 'ros_config', 'offline_twin',
           'RosRun', 'ROS_DEFAULT_CASES', 'ROS_KEYS', 'DISTURBANCES', 'position_bound']

PAPER_LAMBDA = controller_defaults('smc-paper')['lambda1']   # [1/s] (15)/(16): 1
DISTURBANCES = {
    'gaussian': 'Gaussian N(0, 0.5), unbounded (the paper)',
    'truncated': 'Gaussian N(0, 0.5) truncated to |f_i| <= 0.5 (Assumption 1 holds)',
}


@dataclass(frozen=True)
class Case:
    """One controller configuration of the experiment."""

    key: str
    label: str
    controller: str
    law: str
    lam: float | None = None   # [1/s] lambda1 = lambda2; None = the controller's default

    def params(self, limits: LimitParams, dt: float) -> ControllerParams:
        """Return the controller parameters of this case (controller defaults, then lam)."""
        p = ControllerParams(controller=self.controller, law=self.law, limits=limits, dt=dt)
        over: dict[str, float] = dict(controller_defaults(self.controller))
        if self.lam is not None:
            over.update(lambda1=self.lam, lambda2=self.lam)
        return p.with_(**over)


_DEF_LAM = ControllerParams().lambda1
CASES: tuple[Case, ...] = (
    Case('smc-sign', f'smc, (18) sign, lambda={_DEF_LAM:g}', 'smc', 'sign'),
    Case('smc-power', f'smc, (20) power, lambda={_DEF_LAM:g}', 'smc', 'power'),
    Case('smc-proposed', f'smc, (21) proposed, lambda={_DEF_LAM:g}', 'smc', 'proposed'),
    Case('smc-proposed-lam1', f'smc, (21) proposed, lambda={PAPER_LAMBDA:g} (paper)', 'smc',
         'proposed', PAPER_LAMBDA),
    Case('paper-sign', f'smc-paper (literal), (18) sign, lambda={PAPER_LAMBDA:g}', 'smc-paper',
         'sign'),
    Case('paper-power', f'smc-paper (literal), (20) power, lambda={PAPER_LAMBDA:g}',
         'smc-paper', 'power'),
    Case('paper-proposed', f'smc-paper (literal), (21) proposed, lambda={PAPER_LAMBDA:g}',
         'smc-paper', 'proposed'),
    Case('kanayama', 'kanayama (1990)', 'kanayama', 'proposed'),
    Case('smc-atan', f'smc-atan, surface (12), (21) proposed, lambda={_DEF_LAM:g}',
         'smc-atan', 'proposed'),
)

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


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``smc-tracker experiment``."""
    parser.add_argument('--out', metavar='DIR', required=True,
                        help='output directory: DIR/experiment.md and DIR/figures/*.png '
                             '(with --ros: DIR/ros_reproduction.md and DIR/figures_ros/*.png)')
    parser.add_argument('--seeds', metavar='N', type=int, default=None,
                        help='disturbance seeds per case (default 20; with --ros 1)')
    parser.add_argument('--dt', metavar='S', type=float, default=None,
                        help='control and integration step [s] (default 0.001; with --ros the '
                             "config's, 0.01)")
    parser.add_argument('--duration-scale', metavar='X', type=float, default=1.0,
                        help='run each condition for X times its duration (default 1)')
    ros = parser.add_argument_group(
        '--ros', 'the report from bags of ROS runs: each case and seed is one '
        '`smc-tracker run --lockstep` (the nodes over DDS, localhost), measured by the '
        'analyze code and set beside the offline simulation of the same configuration')
    ros.add_argument('--ros', action='store_true',
                     help='run the cases as lockstep ROS runs (about 1x real time each)')
    ros.add_argument('--cases', nargs='+', metavar='KEY', default=None,
                     help=f'cases of --ros (default: {" ".join(ROS_DEFAULT_CASES)}; all: every '
                          f'case: {" ".join(c.key for c in CASES)}); Condition 1 runs those '
                          'with law (21)')
    ros.add_argument('--conditions', nargs='+', choices=('condition1', 'condition2'),
                     default=['condition1', 'condition2'], help='conditions of --ros')
    ros.add_argument('--limits', choices=('on', 'off'), default='on',
                     help="actuator limits of --ros: on = the experiment's "
                          '(LimitParams.experiment, the default), '
                          "off = none (the paper's setting)")
    ros.add_argument('--config', metavar='FILE.yaml', default=None,
                     help='base parameter file of --ros (default: the package config)')
    ros.add_argument('--bags', metavar='DIR', default=None,
                     help='where --ros writes its bags, configs and logs (default DIR/ros_bags)')
    ros.add_argument('--domain-id', metavar='N', type=int, nargs='+', default=None,
                     help='ROS_DOMAIN_ID of the --ros runs; with several, the runs take them in '
                          'turn, so that a run never meets the endpoints of the run just before '
                          'it (default: $ROS_DOMAIN_ID, else a free one)')
    # for tests: cut both conditions to this many seconds
    parser.add_argument('--test-duration', type=float, default=None, help=argparse.SUPPRESS)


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


def _git(*cmd: str) -> str:
    root = Path(__file__).resolve().parents[2]
    try:
        out = subprocess.run(['git', *cmd], cwd=root, capture_output=True, text=True,
                             timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return 'unknown'
    return out.stdout.strip() or 'unknown'


def _dirty() -> str:
    """Tracked files with uncommitted changes (the run used them as they were)."""
    out = _git('status', '--porcelain', '--untracked-files=no')
    if out == 'unknown':
        return 'unknown'
    files = [ln.split(maxsplit=1)[1] for ln in out.splitlines() if len(ln.split()) > 1]
    return ', '.join(f'`{f}`' for f in files) if files else 'none'


@dataclass
class ConditionResult:
    """Metrics and the seed-0 runs of one condition, limit setting and disturbance."""

    condition: str
    limits_name: str
    disturbance: str
    metrics: dict[str, list[RunMetrics]]   # case key -> one per seed
    runs0: dict[str, RunRecord]            # case key -> the seed-0 run
    wall_s: float


def run_condition(name: str, traj: PiecewiseVelocity, duration: float, limits: LimitParams,
                  limits_name: str, seeds: int, dt: float,
                  disturbances: Sequence[str] = ('gaussian',),
                  cases: Sequence[Case] = CASES) -> dict[str, ConditionResult]:
    """One batched simulate call: every disturbance x case x seed; results per disturbance."""
    specs: list[RunSpec] = []
    index: list[tuple[str, Case, int]] = []
    for dist in disturbances:
        for case in cases:
            p = case.params(limits, dt)
            for s in range(seeds):
                specs.append(RunSpec(params=p, initial_pose=(0.0, 0.0, 0.0),
                                     disturbance=DisturbanceParams(seed=s, distribution=dist)))
                index.append((dist, case, s))
    t0 = time.perf_counter()
    out: dict[str, ConditionResult] = {}
    with np.errstate(all='ignore'):
        res = simulate(traj, specs, duration, dt)
        wall = time.perf_counter() - t0
        for dist in disturbances:
            out[dist] = ConditionResult(name, limits_name, dist, {}, {}, wall)
        for i, (dist, case, s) in enumerate(index):
            run = res.run(i)
            prm = specs[i].params
            core = metrics_of_run(run, prm)
            m: RunMetrics = {**core, **extra_metrics(run, core, prm)}
            out[dist].metrics.setdefault(case.key, []).append(m)
            if s == 0:   # arrays of its own: the batch is not kept
                out[dist].runs0[case.key] = run.copy()
    return out


def _table(res: ConditionResult, keys: Sequence[str], cases: Sequence[Case]) -> list[str]:
    head = '| case | ' + ' | '.join(f'{k}' + (f' [{_FMT_UNITS[k]}]' if k in _FMT_UNITS else '')
                                    for k in keys) + ' |'
    lines = [head, '|' + '---|' * (len(keys) + 1)]
    for case in cases:
        ms = res.metrics[case.key]
        lines.append(f'| {case.label} | ' + ' | '.join(summarise(ms, k) for k in keys) + ' |')
    return lines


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


def _mean(res: ConditionResult, case: str, key: str) -> float | None:
    st = _stat(res, case, key)
    return None if st is None else st.mean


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


SETTINGS = (('off', 'gaussian'), ('off', 'truncated'), ('on', 'gaussian'))
_SET_NAME = {('off', 'gaussian'): "limits off, Gaussian (the paper's setting)",
             ('off', 'truncated'): 'limits off, truncated (Assumption 1 holds)',
             ('on', 'gaussian'): 'default limits, Gaussian',
             ('on', 'truncated'): 'default limits, truncated'}


def _claims(results: dict[tuple[str, str, str], ConditionResult], seeds: int,
            bound3: float) -> list[str]:
    """
    Table: each claim of the paper, its quantity, ours measured the same way, a verdict.

    One line per setting (limits x disturbance) in the 'ours' and 'verdict'
    cells. The verdicts come from the numbers by the rules stated under the
    table; none uses a percentage window.
    """
    lines = ["| # | the paper says | the paper's quantity | ours, measured the same way "
             '(mean ± sd over the seeds) | verdict |', '|---|---|---|---|---|']

    def row(num: str, claim: str, qty: str, cells: list[tuple[str, str]]) -> None:
        ours = '<br>'.join(f'*{_SET_NAME[s]}*: {o}' for s, (o, _) in zip(SETTINGS, cells))
        verd = '<br>'.join(f'*{_SET_NAME[s]}*: {v}' for s, (_, v) in zip(SETTINGS, cells))
        # a | inside a cell (|S(0)|, |x_e|) would end the cell: escape it
        lines.append(f'| {num} | ' + ' | '.join(c.replace('|', '\\|')
                                                for c in (claim, qty, ours, verd)) + ' |')

    # 1. Condition 1 reaches [5, 3, pi/4] exactly
    cells = []
    for lim, dist in SETTINGS:
        r = results[('condition1', lim, dist)]
        o, v = [], []
        for key, name in (('smc-proposed', 'smc'), ('paper-proposed', 'smc-paper')):
            fe = _stat(r, key, 'final_position_error_m')
            fh = _stat(r, key, 'final_heading_error_rad')
            dv = _divergence(r, key)
            o.append(f'{name}: position {fe.text(" m") if fe else "none"}, heading '
                     f'{fh.text(" rad") if fh else "none"}' + (f', **{dv}**' if dv else ''))
            if fe is None or fh is None:
                v.append(f'{name}: not measurable ({dv})')
            elif fe.hi < 0.01 and fh.hi < 0.02:
                v.append(f'{name}: holds (every seed within 1 cm and 0.02 rad)')
            elif fe.hi < 0.01:
                v.append(f'{name}: position holds, heading does **not** (it keeps the '
                         f'direction of approach, {_num(fh.mean)} rad; the proof assumes the '
                         'heading is tangent to the path, which a reference at rest has not)')
            else:
                v.append(f'{name}: does **not** hold (position error {_num(fe.mean)} m)')
        cells.append(('; '.join(o), '; '.join(v)))
    row('1', 'Condition 1, (21): from the origin the robot reaches [5, 3, pi/4] exactly '
        '(Figs. 3, 4)', 'final position and heading error (the figure shows them go to 0)',
        cells)

    # 2. sign law: about 6.8 s to follow the trajectory
    cells = []
    for lim, dist in SETTINGS:
        r = results[('condition2', lim, dist)]
        o, v = [], []
        for key in ('smc-sign', 'paper-sign'):
            pc = _stat(r, key, 'posture_convergence_s')
            fr = _stat(r, key, 'reaching_time_first_entry_s')
            t19 = _stat(r, key, 'sign_law_reach_s')
            dv = _divergence(r, key)
            o.append(f'{key}: posture convergence {pc.text(" s") if pc else "never"}; '
                     f'surface first entry {fr.text(" s") if fr else "never"} '
                     f"(law (18)'s own t_r = max |s_i(0)| / (k_i + l_i) = "
                     f'{_fmt(t19.mean if t19 else None, " s")})' + (f'; **{dv}**' if dv else ''))
            if dv:
                v.append(f'{key}: **does not hold**: it does not follow the reference, {dv}')
            elif lim == 'on' and pc is not None and pc.lo > 3.0:
                v.append(f'{key}: {_time_verdict(6.8, pc, "posture convergence")}; before 3 s '
                         f'it is infeasible under v_max: the error is >= {bound3:.2f} m for '
                         't <= 3 s')
            else:
                v.append(f'{key}: {_time_verdict(6.8, pc, "posture convergence")}')
        cells.append(('; '.join(o), '; '.join(v)))
    row('2', 'Condition 2, (18) sign: "takes about 6.8 seconds to make a mobile robot follow '
        'a given reference trajectory" (Fig. 6)',
        'time until the posture errors reach 0 (read off Fig. 6); not the surface reaching '
        'time, which (19) fixes at |S(0)| / K', cells)

    # 3. sign law: severe chattering; (21) no large chattering
    cells = []
    for lim, dist in SETTINGS:
        r = results[('condition2', lim, dist)]
        ch = {law: _stat(r, f'smc-{law}', 'chattering_rms_u1_m_s2')
              for law in ('sign', 'power', 'proposed')}
        ch2 = {law: _stat(r, f'smc-{law}', 'chattering_rms_u2_rad_s2')
               for law in ('sign', 'power', 'proposed')}
        parts = []
        for law in ('sign', 'power', 'proposed'):
            c1s, c2s = ch[law], ch2[law]
            parts.append(f'{law}: u1 {c1s.text(" m/s^2") if c1s else "—"}, u2 '
                         f'{c2s.text(" rad/s^2") if c2s else "—"}')
        ours = '; '.join(parts)
        sp = _larger(ch['sign'], ch['proposed'])
        pp = _larger(ch['proposed'], ch['power'])
        words = {'larger': 'holds', 'smaller': '**does not hold**',
                 'indistinguishable': '**not shown** (indistinguishable)',
                 'not measurable': 'not measurable (no sliding phase)'}
        verdict = ('(18) chatters more than (21): ' + words[sp]
                   + f'; (21) against (20): (21) is {pp}'
                   + (' (the paper implies (21) chatters least; it does not: near S = 0 the '
                      'denominator of R(S) tends to 1, so k R(S) ~ k |S|^0.3 stays larger in '
                      "the switching band than (20)'s k |S|^1.5; docs/paper.md)"
                      if pp == 'larger' else ''))
        cells.append((ours, verdict))
    row('3', '(18) has "the severe chattering phenomenon"; (21) has "not ... the large '
        'chattering" (Figs. 6, 8, 9)', 'the amplitude of the switching of u in the sliding '
        'phase (read off Fig. 9)', cells)

    # 4. power law: reaching time about 1.0 s, heading error after convergence
    cells = []
    for lim, dist in SETTINGS:
        r = results[('condition2', lim, dist)]
        o, v = [], []
        for key in ('smc-power', 'paper-power'):
            fr = _stat(r, key, 'reaching_time_first_entry_s')
            dv = _divergence(r, key)
            o.append(f'{key}: surface first entry {fr.text(" s") if fr else "never"}'
                     + (f'; **{dv}**' if dv else ''))
            if fr is None and lim == 'on':
                v.append(f'{key}: never in 0-3 s; infeasible there under v_max (error >= '
                         f'{bound3:.2f} m until the reference slows at 3 s)')
            elif dv:
                v.append(f'{key}: {_time_verdict(1.0, fr, "the surface")}, then **{dv}**')
            else:
                v.append(f'{key}: {_time_verdict(1.0, fr, "the surface")}')
        he_p = _stat(r, 'smc-power', 'steady_rms_heading_error_rad')
        he_q = _stat(r, 'smc-proposed', 'steady_rms_heading_error_rad')
        o.append(f'steady RMS theta_e: (20) {he_p.text(" rad") if he_p else "—"}, (21) '
                 f'{he_q.text(" rad") if he_q else "—"}')
        cmp = _larger(he_p, he_q)
        v.append('(20) leaves more heading error than (21): '
                 + {'larger': 'holds', 'smaller': '**does not hold** (it leaves less)',
                    'indistinguishable': '**not shown** (the difference is within twice its '
                    'standard error)', 'not measurable': 'not measurable'}[cmp])
        cells.append(('; '.join(o), '; '.join(v)))
    row('4', 'Condition 2, (20) power: "the small reaching time, about 1.0 seconds, but there '
        'exist errors in the heading angle even after converged" (Fig. 7)',
        'surface reaching time; RMS of theta_e after convergence (second half of the run)',
        cells)

    # 5. proposed law: posture errors converge in 1.0 s
    cells = []
    for lim, dist in SETTINGS:
        r = results[('condition2', lim, dist)]
        o, v = [], []
        for key in ('smc-proposed', 'smc-proposed-lam1', 'paper-proposed'):
            pc = _stat(r, key, 'posture_convergence_s')
            fr = _stat(r, key, 'reaching_time_first_entry_s')
            pb = _stat(r, key, 'posture_bound_s')
            dv = _divergence(r, key)
            o.append(f'{key}: posture convergence {pc.text(" s") if pc else "never"}; '
                     f'surface first entry {fr.text(" s") if fr else "never"}'
                     + (f'; **{dv}**' if dv else ''))
            if dv:
                v.append(f'{key}: **does not hold**: {dv}')
            elif pb is not None and pb.lo > 1.0:
                v.append(f'{key}: **infeasible** on the surface: the earliest posture '
                         f'convergence after the first entry is {_num(pb.lo)} s (bound '
                         't_r + ln((|x_e(t_r)| + m/lambda) / (0.05 + m/lambda)) / lambda, '
                         'm = max |s1| after t_r, smallest over the seeds)')
            elif fr is None and lim == 'on':
                v.append(f'{key}: **infeasible** under v_max: the error is >= {bound3:.2f} m '
                         'for t <= 3 s')
            else:
                v.append(f'{key}: {_time_verdict(1.0, pc, "posture convergence")}')
        cells.append(('; '.join(o), '; '.join(v)))
    row('5', 'Condition 2, (21) proposed: "takes 1.0 seconds to make the posture errors '
        'converge to zero" (Fig. 8)', 'time until the posture errors reach 0 (5 cm, 0.05 rad '
        'here)', cells)
    lines.append('')
    lines.append(
        f'Over {seeds} seeds per cell. Rules of the verdicts: a time is *consistent* with the '
        "paper's 'about X s' when X lies within the range of ours over the seeds, and "
        '*differs* otherwise (earlier or later, with the numbers); a comparison between two '
        'laws *holds* when the means differ in the claimed direction by more than twice the '
        'standard error of their difference, is *not shown* when they differ by less, and '
        '*does not hold* when they differ the other way; *infeasible* gives the bound that '
        'rules the claim out (docs/paper.md, "Bounds"). "Exactly" is read as within 1 cm and '
        '0.02 rad in every seed. Posture convergence: the first time position error < '
        f'{SETTLE_POSITION} m and |theta_e| < {SETTLE_HEADING} rad; surface first entry: the '
        'first time |s_i| <= eps_i (eps in the tables, reach_band_s1/s2).')
    return lines


def _figures(out: Path, results: dict[tuple[str, str, str], ConditionResult]
             ) -> list[tuple[str, str]]:
    """Write the PNGs (Gaussian disturbance, seed 0); returns (file name, caption) pairs."""
    from smc_tracker.tools import plotting as pl
    figs: list[tuple[str, str]] = []
    fd = out / 'figures'
    lab = {c.key: c.label for c in CASES}

    def add(name: str, caption: str) -> str:
        figs.append((name, caption))
        return str(fd / name)

    for lim, lname in (('off', 'limits off (paper setting)'), ('on', 'default limits')):
        r1, r2 = results[('condition1', lim, 'gaussian')], results[('condition2', lim, 'gaussian')]
        sfx = '' if lim == 'off' else '_limits'
        keys1 = ['smc-proposed', 'smc-proposed-lam1', 'paper-proposed', 'kanayama', 'smc-atan']
        pl.plot_xy(add(f'fig3_condition1_xy{sfx}.png',
                       f'Fig. 3: Condition 1, XY paths, seed 0, {lname}'),
                   [r1.runs0[k] for k in keys1], [lab[k] for k in keys1],
                   title=f'Condition 1, {lname}')
        pl.plot_errors(add(f'fig4_condition1_errors{sfx}.png',
                           f'Fig. 4: Condition 1, posture errors, (21) proposed and the '
                           f'surface-(12) baseline, seed 0, {lname}'),
                       [r1.runs0[k] for k in ('smc-proposed', 'smc-atan')],
                       [lab['smc-proposed'], lab['smc-atan']],
                       title=f'Condition 1 errors, {lname}')
        keys2 = ['smc-sign', 'smc-power', 'smc-proposed']
        pl.plot_xy(add(f'fig5_condition2_xy{sfx}.png',
                       f'Fig. 5: Condition 2, XY paths of the three laws (smc), seed 0, {lname}'),
                   [r2.runs0[k] for k in keys2], [lab[k] for k in keys2],
                   title=f'Condition 2, {lname}')
        for num, law in (('6', 'sign'), ('7', 'power'), ('8', 'proposed')):
            pl.plot_errors(add(f'fig{num}_condition2_errors_{law}{sfx}.png',
                               f'Fig. {num}: Condition 2, posture errors with law '
                               f'{ {"sign": "(18)", "power": "(20)", "proposed": "(21)"}[law]} '
                               f'(smc), seed 0, {lname}'),
                           [r2.runs0[f'smc-{law}']], [lab[f'smc-{law}']],
                           title=f'Condition 2, {lab[f"smc-{law}"]}, {lname}')
        pl.plot_controls(add(f'fig9_condition2_controls_proposed{sfx}.png',
                             f'Fig. 9: Condition 2, control input u and wheel torques of the '
                             f'proposed controller (smc, (21)), seed 0, {lname}'),
                         [r2.runs0['smc-proposed']], [lab['smc-proposed']],
                         title=f'Condition 2, control input, {lname}')
        keysp = ['paper-sign', 'paper-power', 'paper-proposed']
        pl.plot_errors(add(f'extra_condition2_errors_smc_paper{sfx}.png',
                           f'Extra: Condition 2, the literal law smc-paper (lambda=1), the three '
                           f'laws, seed 0, {lname}; a dotted red line marks a divergence'),
                       [r2.runs0[k] for k in keysp], [lab[k] for k in keysp],
                       title=f'Condition 2, literal law, {lname}')
        pl.plot_xy(add(f'extra_condition2_xy_baselines{sfx}.png',
                       f'Extra: Condition 2, XY paths: smc (21) with lambda 2 and 1, '
                       f'smc-paper (21), kanayama, smc-atan, seed 0, {lname}'),
                   [r2.runs0[k] for k in keys1], [lab[k] for k in keys1],
                   title=f'Condition 2, controllers, {lname}')
        pl.plot_surfaces(add(f'extra_condition2_surfaces{sfx}.png',
                             f'Extra: Condition 2, sliding surfaces of the three laws (smc) '
                             f'and of (21) with lambda=1, seed 0, {lname}'),
                         [r2.runs0[k] for k in keys2 + ['smc-proposed-lam1']],
                         [lab[k] for k in keys2 + ['smc-proposed-lam1']],
                         title=f'Condition 2 surfaces, {lname}')
    return figs


def run_experiment(out: Path, seeds: int, dt: float, test_duration: float | None,
                   command: str, duration_scale: float = 1.0) -> Path:
    """Run every condition x limit setting x disturbance, write the report; returns its path."""
    t_start = time.perf_counter()
    conds = {'condition1': condition1(), 'condition2': condition2()}
    durations = {k: (test_duration if test_duration is not None
                     else duration_scale * float(v.duration))
                 for k, v in conds.items()}
    results: dict[tuple[str, str, str], ConditionResult] = {}
    for lim, limits in (('on', LimitParams.experiment()), ('off', LimitParams.off())):
        for name, traj in conds.items():
            per = run_condition(name, traj, durations[name], limits, lim, seeds, dt,
                                tuple(DISTURBANCES))
            for dist, r in per.items():
                results[(name, lim, dist)] = r
    sim_wall = time.perf_counter() - t_start
    out.mkdir(parents=True, exist_ok=True)
    figs = _figures(out, results)
    wall = time.perf_counter() - t_start
    bound3 = position_bound(conds['condition2'], LimitParams.experiment().v_max,
                            min(3.0, durations['condition2']))
    with np.errstate(all='ignore'):
        text = _report(results, figs, seeds, dt, durations, command, sim_wall, wall, bound3)
    path = out / 'experiment.md'
    path.write_text(text)
    return path


TRACK_KEYS = ('finite', 'diverged_at_s', 'control_period_s', 'reach_band_s1', 'reach_band_s2',
              'reaching_time_first_entry_s', 'worst_segment_reaching_time_s',
              'mean_segment_reaching_time_s', 'segments', 'segments_reached', 'last_band_entry_s',
              'posture_convergence_s', 'posture_bound_s', 'settling_time_s',
              'worst_segment_settling_time_s', 'mean_segment_settling_time_s')
CTRL_KEYS = ('rms_position_error_m', 'steady_rms_position_error_m', 'final_position_error_m',
             'final_heading_error_rad', 'steady_rms_heading_error_rad',
             'chattering_rms_u1_m_s2', 'chattering_rms_u2_rad_s2', 'u_total_variation_per_s',
             'control_effort', 'xe_at_reach_m', 'sign_law_reach_s')


def _report(results: dict[tuple[str, str, str], ConditionResult], figs: list[tuple[str, str]],
            seeds: int, dt: float, durations: dict[str, float], command: str,
            sim_wall: float, wall: float, bound3: float) -> str:
    lim = LimitParams.experiment()
    p0 = ControllerParams()
    d0 = DisturbanceParams()
    n_cases = len(CASES) * seeds
    L: list[str] = []
    L += ["# Reproduction of the paper's section 4 (offline simulation)", '',
          'Generated by `smc-tracker experiment`; do not edit by hand (rerun the command).', '',
          f'- command: `{command}`',
          f'- git commit: `{_git("rev-parse", "HEAD")}` '
          f'(`git describe --always --dirty`: `{_git("describe", "--always", "--dirty")}`; '
          f'tracked files modified in the working tree: {_dirty()})',
          f'- date (UTC): {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M}',
          f'- wall time: {wall:.1f} s ({sim_wall:.1f} s simulation, '
          f'{len(results) // len(DISTURBANCES)} batched `simulate` calls of '
          f'{n_cases * len(DISTURBANCES)} runs each)',
          f'- seeds: {seeds} per case (disturbance seeds 0..{seeds - 1}); control period '
          f'dt = {dt * 1e3:g} ms (RK4 integration at the same step, control at every step)',
          f'- durations: Condition 1 {durations["condition1"]:g} s, Condition 2 '
          f'{durations["condition2"]:g} s',
          '- robot starts at [0, 0, 0] at rest; reference starts at [5, 3, pi/4]; Condition 2 '
          "w_r on [3, 7.7) s = -0.5 rad/s (the digit is lost in the paper's text; "
          'docs/paper.md)',
          f'- gains (section 4): k1 = k2 = {p0.k1:g}, alpha = {p0.alpha:g}, beta = {p0.beta:g}, '
          f'gamma = {p0.gamma:g}, P = {p0.p:g}, alpha = {p0.alpha_power:g} for (20); robust '
          f'gains l1 = l2 = {p0.l1:g} (> the stated bound 0.5)',
          f'- surface gain lambda (s = d/dt e + lambda e): `smc` default {p0.lambda1:g}; '
          f"`smc-paper` default {PAPER_LAMBDA:g} (the paper's (15)/(16)); rows say which",
          f'- `smc` regularisation: aim point d = {p0.lookahead_time:g} s x |v_r| ahead '
          f'(filter {p0.lookahead_filter:g} s), arrival radius {p0.arrival_radius:g} m, '
          f'|det| floor {p0.det_min:g} (see docs/design.md); `smc-paper` has none of these',
          f'- disturbances, a new sample every {d0.period * 1e3:g} ms: (a) '
          f'{DISTURBANCES["gaussian"]}: |f_i| > l = {p0.l1:g} on about 40 % of the samples, '
          'so the sliding mode cannot be held and Assumption 1 fails; (b) '
          f'{DISTURBANCES["truncated"]} (`--disturbance truncated`; docs/paper.md says why '
          'truncation rather than clipping)',
          f'- default limits: |v| <= {lim.v_max:g} m/s, |w| <= {lim.w_max:g} rad/s, '
          f'|vdot| <= {lim.vdot_max:g} m/s^2, |wdot| <= {lim.wdot_max:g} rad/s^2, '
          f'|tau| <= {lim.tau_max:g} N m per wheel; "limits off" = none (the paper\'s setting)',
          f'- metrics (`smc_tracker/core/metrics.py`, `schema_version` 2; docs/paper.md '
          '"Metrics"): '
          'reaching time = the first entry of S into |s_i| <= eps_i, eps_i = max(0.05, '
          '2 dt (k_i + l_i)), measured again from each velocity step of Condition 2; '
          f'chattering = RMS of u minus its centred {CHATTER_WINDOW:g} s moving average over '
          'the sliding phase, in the units of u',
          '']
    L += ["## The paper's claims beside the same quantities measured here", '']
    L += _claims(results, seeds, bound3)
    L += ['', 'By construction (not measured): the paper gives no robot parameters, integration '
          'step, disturbance sampling period or actuator limits; the values above are the '
          "package's choices. The `smc` rows are not the paper's law: they aim ahead of the "
          'reference, switch to theta_r inside the arrival radius and floor the determinant of '
          'the 2x2 acceleration solve; `smc-paper` rows are the literal law (with the coupled '
          'derivative terms of (28) solved exactly, which the paper leaves implicit).', '']
    L += ['## Tables', '',
          'Each cell: mean ± sample standard deviation over the seeds for which the metric '
          'exists; "(n/N)" when it exists for only n of the N runs (a run that never settles '
          'has no settling time; a diverged run counts only for finite, diverged_at_s and the '
          'times that precede the divergence: first entry, posture convergence and its '
          'bound); "—" when it exists for none. `diverged_at_s`: range of divergence times. '
          'Definitions: `smc_tracker/core/metrics.py`; steady_rms_heading_error_rad (RMS of '
          'theta_e over the second half), xe_at_reach_m, sign_law_reach_s and posture_bound_s: '
          '`extra_metrics` in `smc_tracker/tools/experiment.py`. A segment is the time between '
          'two velocity steps of the reference (Condition 2: 0, 3, 7.7, 10, 15 s; Condition 1: '
          'one). For `kanayama` the "surfaces" are its velocity errors.', '']
    for cond, cname in (('condition1', 'Condition 1 (reference at rest)'),
                        ('condition2', 'Condition 2 (complicated line)')):
        for lim_key, lname in (('off', 'limits off (paper setting)'), ('on', 'default limits')):
            for dist in DISTURBANCES:
                r = results[(cond, lim_key, dist)]
                L += [f'### {cname}, {lname}, {dist} disturbance', '']
                L += _table(r, TRACK_KEYS, CASES) + ['']
                L += _table(r, CTRL_KEYS, CASES) + ['']
    L += ['## Figures', '', 'Gaussian disturbance, seed 0.', '']
    for name, cap in figs:
        L += [f'**{cap}**', '', f'![{cap}](figures/{name})', '']
    assert set(METRIC_KEYS) - {'schema_version'} <= set(TRACK_KEYS + CTRL_KEYS)
    return '\n'.join(L)


# ---------------------------------------------------------------- --ros: from bags of ROS runs

ROS_DEFAULT_CASES = ('smc-sign', 'smc-power', 'smc-proposed')
ROS_KEYS = METRIC_KEYS + ('steady_rms_heading_error_rad',)
ROS_RUN_TIMEOUT = 60.0   # [s] of wall time per run beyond 3x its duration


@dataclass
class RosRun:
    """One lockstep ROS run and its offline twin: metrics of each, the bag's series."""

    condition: str
    case: Case
    seed: int
    duration: float
    bag: Path
    config: Path
    ros: RunMetrics       # from the bag (analyze)
    offline: RunMetrics   # of the offline twin (simulate)
    series: RunRecord     # the bag's control steps (bagio.as_sim_run)
    steps: int
    source: str
    wall_s: float
    domain_id: int = 0
    retried: str = ''   # why a first attempt was discarded ('' = none was)

    @property
    def label(self) -> str:
        """Return 'condition2 smc-proposed seed 0'."""
        return f'{self.condition} {self.case.key} seed {self.seed}'


def ros_config(base: Path, out: Path, condition: str, case: Case, seed: int, duration: float,
               dt: float, limits_off: bool) -> Path:
    """Write the parameter file of one ROS run: ``base`` with the case, seed and condition."""
    import yaml
    data = yaml.safe_load(base.read_text())
    if not isinstance(data, dict):
        msg = f'--config {str(base)!r}: expected a mapping of node names'
        raise BadConfigError(msg)

    def block(node: str) -> dict[str, Any]:
        key = next((k for k in data if str(k).lstrip('/') == node), node)
        data.setdefault(key, {}).setdefault('ros__parameters', {})
        return data[key]['ros__parameters']

    ref, ctl, rob = block('reference_publisher'), block('smc_controller'), block('sim_robot')
    ref.update(trajectory=condition, duration=float(duration), dt=float(dt))
    ctl.update(controller=case.controller, law=case.law, dt=float(dt))
    if case.lam is not None:
        ctl.update(lambda1=float(case.lam), lambda2=float(case.lam))
    lim = LimitParams.off() if limits_off else LimitParams.experiment()
    for name in ('v_max', 'w_max', 'vdot_max', 'wdot_max', 'tau_max'):
        ctl[f'limits.{name}'] = float(getattr(lim, name))
    rob.update({'dt': float(dt), 'disturbance.seed': int(seed)})
    # nested keys ('limits': {'v_max': ...}) and flat ones ('limits.v_max') must not both exist
    for blk in (ref, ctl, rob):
        for k in [k for k, v in blk.items() if isinstance(v, dict)]:
            for sub, val in blk.pop(k).items():
                blk.setdefault(f'{k}.{sub}', val)
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return out


def offline_twin(config: Path, duration: float) -> RunMetrics:
    """
    Metrics of the offline run of a ROS run's parameter file.

    ``simulate(..., backend='scalar', yaw_through_quaternion=True)``: the
    nodes' arithmetic, headings through the messages' quaternions.
    """
    from smc_tracker.params import load_config
    cfg = load_config(config)
    spec = RunSpec(cfg.controller, cfg.initial_pose, cfg.initial_velocity, cfg.disturbance)
    with np.errstate(all='ignore'):
        run = simulate(cfg.trajectory, [spec], duration, cfg.dt, backend='scalar',
                       yaw_through_quaternion=True).run(0)
        core = metrics_of_run(run, cfg.controller)
        m: RunMetrics = {**core, **extra_metrics(run, core, cfg.controller)}
    return m


def ros_run(bags: Path, condition: str, case: Case, seed: int, duration: float, dt: float,
            limits_off: bool, base_config: Path, domain_id: int) -> RosRun:
    """
    One lockstep ROS run (``smc-tracker run --lockstep``), measured from its bag.

    The bag is read and measured by the analyze code (``analyze_bags``,
    trimmed to ``duration``: the control steps in [t0, t0 + duration)).
    """
    import os
    from smc_tracker.tools import analyze
    name = f'{condition}-{case.key}-s{seed}'
    bag = bags / name
    if bag.exists():
        msg = f'--bags: {str(bag)!r} exists already; a bag is never overwritten'
        raise BadInputError(msg)
    cfg = ros_config(base_config, bags / f'{name}.yaml', condition, case, seed, duration, dt,
                     limits_off)
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = str(domain_id)
    root = str(Path(__file__).resolve().parents[2])
    env['PYTHONPATH'] = root + (os.pathsep + env['PYTHONPATH'] if env.get('PYTHONPATH') else '')
    cmd = [sys.executable, '-m', 'smc_tracker.tools.cli', 'run', '--lockstep', '--config',
           str(cfg), '--duration', repr(float(duration)), '--bag', str(bag), '--domain-id',
           str(domain_id), '--quiet']
    t0 = time.perf_counter()
    log = bags / f'{name}.log'
    with open(log, 'w') as fh:
        try:
            proc = subprocess.run(cmd, env=env, stdout=fh, stderr=subprocess.STDOUT,
                                  stdin=subprocess.DEVNULL, check=False,
                                  timeout=3.0 * duration + ROS_RUN_TIMEOUT)
        except subprocess.TimeoutExpired:
            msg = f'ROS run {name} timed out; its output: {log}'
            raise RuntimeError(msg) from None
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        tail = '\n'.join(log.read_text(errors='replace').splitlines()[-15:])
        msg = f'ROS run {name} failed (exit {proc.returncode}); {log}:\n{tail}'
        raise RuntimeError(msg)
    res = analyze.analyze_bags([str(bag)], duration=duration, progress=False)[0]
    k_steps = int(round(duration / dt))
    if res['samples'] != k_steps:
        msg = (f'ROS run {name}: the bag holds {res["samples"]} control steps in the first '
               f'{duration:g} s, expected {k_steps} (lockstep); bag {bag}')
        raise RuntimeError(msg)
    with np.errstate(all='ignore'):
        ros: RunMetrics = {**res['metrics'], **extra_metrics(res['series'], res['metrics'], None)}
    return RosRun(condition, case, seed, duration, bag, cfg, ros, offline_twin(cfg, duration),
                  res['series'], res['samples'], res['source'], wall, domain_id)


def _val(v: Any) -> str:
    """Full-precision cell: 10 significant digits, null, true/false."""
    if v is None:
        return 'null'
    if isinstance(v, (bool, np.bool_)):
        return 'true' if v else 'false'
    v = float(v)
    return f'{v:.10g}' if math.isfinite(v) else 'null'


def _diff(a: Any, b: Any) -> tuple[float, float] | None:
    """Return (|a - b|, relative) of two metric values; (0, 0) when equal; None if unlike."""
    if a is None or b is None or isinstance(a, (bool, np.bool_)) \
            or isinstance(b, (bool, np.bool_)):
        return (0.0, 0.0) if a == b else None
    a, b = float(a), float(b)
    if not (math.isfinite(a) and math.isfinite(b)):
        return (0.0, 0.0) if (math.isnan(a) and math.isnan(b)) or a == b else None
    d = abs(a - b)
    return d, d / max(abs(a), abs(b), 1e-300)


def ros_comparison_table(runs: Sequence[RosRun]) -> list[str]:
    """Markdown: every metric of every run, from the bag and offline, and their difference."""
    lines = ['| run | metric | ROS bag (analyze) | offline (simulate) | abs. difference '
             '| rel. difference |', '|---|---|---|---|---|---|']
    for r in runs:
        for k in ROS_KEYS:
            d = _diff(r.ros.get(k), r.offline.get(k))
            dc = ('**differ**', '**differ**') if d is None else (f'{d[0]:.2e}', f'{d[1]:.2e}')
            lines.append(f'| {r.label} | {k} | {_val(r.ros.get(k))} | '
                         f'{_val(r.offline.get(k))} | {dc[0]} | {dc[1]} |')
    return lines


def per_case_difference(runs: Sequence[RosRun]) -> dict[str, float]:
    """Largest relative difference bag vs offline per (condition, case) (inf if one differs)."""
    out: dict[str, float] = {}
    for r in runs:
        key = f'{r.condition} {r.case.key}'
        worst = out.get(key, 0.0)
        for k in ROS_KEYS:
            d = _diff(r.ros.get(k), r.offline.get(k))
            worst = math.inf if d is None else max(worst, d[1])
        out[key] = worst
    return out


def max_rel_difference(runs: Sequence[RosRun]) -> float:
    """Largest relative difference bag vs offline over every run and key (inf if one differs)."""
    worst = 0.0
    for r in runs:
        for k in ROS_KEYS:
            d = _diff(r.ros.get(k), r.offline.get(k))
            worst = math.inf if d is None else max(worst, d[1])
    return worst


def _ros_figures(out: Path, runs: Sequence[RosRun]) -> list[tuple[str, str]]:
    """Write PNGs from the bags (first seed, cases overlaid per condition) to figures_ros."""
    from smc_tracker.tools import plotting as pl
    fd = out / 'figures_ros'
    figs: list[tuple[str, str]] = []
    for cond in ('condition1', 'condition2'):
        sel = [r for r in runs if r.condition == cond and r.seed == min(x.seed for x in runs)]
        if not sel:
            continue
        series, labs = [r.series for r in sel], [r.case.label for r in sel]
        cname = {'condition1': 'Condition 1', 'condition2': 'Condition 2'}[cond]
        for kind, fn, what in (('xy', pl.plot_xy, 'XY paths'),
                               ('errors', pl.plot_errors, 'posture errors'),
                               ('surfaces', pl.plot_surfaces, 'sliding surfaces'),
                               ('controls', pl.plot_controls, 'control inputs u')):
            name = f'{cond}_{kind}.png'
            cap = f'{cname}, {what}, from the bags of the lockstep ROS runs (seed {sel[0].seed})'
            if kind == 'controls':
                pl.plot_controls(fd / name, series, labs, title=cap,
                                 torques=all(x.has_signal('tau_r') for x in series))
            else:
                fn(fd / name, series, labs, title=f'{cname} (ROS bags)')
            figs.append((name, cap))
    return figs


def ros_report(runs: Sequence[RosRun], figs: list[tuple[str, str]], command: str, seeds: int,
               dt: float, limits_off: bool, domains: Sequence[int], wall: float, base: Path,
               bags: Path) -> str:
    """Markdown of ``experiment --ros``: paper claims, bag vs offline, runs, figures."""
    from smc_tracker.tools import analyze
    L: list[str] = []
    ros_wall = sum(r.wall_s for r in runs)
    worst = max_rel_difference(runs)
    L += ["# Reproduction of the paper's section 4 from ROS runs (bags)", '',
          'Generated by `smc-tracker experiment --ros`; do not edit by hand (rerun the '
          'command).', '',
          f'- command: `{command}`',
          f'- git commit: `{_git("rev-parse", "HEAD")}` '
          f'(`git describe --always --dirty`: `{_git("describe", "--always", "--dirty")}`; '
          f'tracked files modified in the working tree: {_dirty()})',
          f'- date (UTC): {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M}',
          f'- wall time: {wall:.1f} s, of which {ros_wall:.1f} s in {len(runs)} ROS runs '
          f'({ros_wall / max(sum(r.duration for r in runs), 1e-9):.2f} s of wall time per s '
          'of run, start-up and shut-down included)',
          f'- each run: `smc-tracker run --lockstep` with the package config `{base.name}` '
          'changed per case (controller, law, lambda, limits, disturbance seed, trajectory, '
          'duration): the four nodes (`bag_recorder`, `smc_controller`, '
          '`reference_publisher`, `sim_robot`) as processes over DDS (Fast DDS, '
          '`ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`, `ROS_DOMAIN_ID` '
          f'{", ".join(map(str, domains))}{" in turn" if len(domains) > 1 else ""}), on '
          'simulation time, the robot stepping once the command for the step has arrived; '
          f'recorded to an MCAP bag (bags, configs and logs in `{bags}`, not committed)',
          f'- dt = {dt * 1e3:g} ms (control, integration and reference period); seeds: '
          f'{seeds} (disturbance seeds 0..{seeds - 1}); limits: '
          + ("off (the paper's setting)" if limits_off else "the experiment's (2 g)"),
          '- measured from each bag by the analyze code (`analyze.analyze_bags(bag, '
          'duration=D)`, as `smc-tracker analyze BAG --duration D`): the control steps '
          'stamped in [t0, t0 + D), s1, s2, u1, u2 from `controller_state`; the offline twin '
          "of the same parameter file: `simulate(..., backend='scalar', "
          'yaw_through_quaternion=True)`, measured by `metrics_of_run`; '
          'steady_rms_heading_error_rad by `extra_metrics` on both',
          '']
    L += ['## Bags against the offline simulation', '',
          f'Largest relative difference over every run and metric: **{worst:.2e}** '
          + ('(they agree, as lockstep promises).' if worst <= 1e-9 else
             '(**they do not agree to 1e-9**).'), '']
    if worst > 1e-9:
        L += ['Largest relative difference per case (over its seeds and metrics):', '']
        L += [f'- {key}: {d:.2e}' for key, d in per_case_difference(runs).items()]
        L += ['', 'The nodes track the reference through the `trajectory` topic: the '
              'controller samples the received points (`SampledTrajectory`), which equal '
              'the analytic reference offline to the last few bits (about 1e-14 m); a '
              'case whose runs amplify round-off (the literal `smc-paper` controller, '
              'most of all with the sign law (18)) then ends apart. A case at 1e-9 or '
              'below agrees as lockstep promises.', '']
    c2 = [r for r in runs if r.condition == 'condition2']
    if c2:
        res: list[analyze.MeasuredBag] = [{'bag': str(r.bag), 'metrics': r.ros} for r in c2]
        L += ["## Condition 2: the paper's claims beside the bags", '',
              'The table of `smc-tracker analyze --report` (`analyze.paper_table`) over the '
              'Condition 2 bags:', '']
        L += analyze.paper_table(res, [f'{r.label} ({r.case.label})' for r in c2])
        L += ['', 'Reaching time (first entry of S into the band, the reaching time of '
              'sliding-mode control) from the bags: '
              + ', '.join(f'{r.case.key} seed {r.seed}: '
                          f'{_fmt(_clean(r.ros["reaching_time_first_entry_s"]), " s")}'
                          for r in c2) + '.', '']
    c1 = [r for r in runs if r.condition == 'condition1']
    if c1:
        L += ['## Condition 1: reaching [5, 3, pi/4]', '',
              '| run | final position error [m] | final heading error [rad] | settling time [s] '
              '| paper claim |', '|---|---|---|---|---|']
        for r in c1:
            L.append(f'| {r.label} ({r.case.label}) | {_val(r.ros["final_position_error_m"])} | '
                     f'{_val(r.ros["final_heading_error_rad"])} | '
                     f'{_val(r.ros["settling_time_s"])} | starts at the origin and reaches '
                     '[5, 3, pi/4] exactly |')
        L += ['']
    L += ['## Every metric: bag and offline', '',
          'Metric definitions: `smc_tracker/core/metrics.py`; steady_rms_heading_error_rad: '
          '`extra_metrics` in `smc_tracker/tools/experiment.py`. Values to 10 significant '
          'digits; difference = |bag - offline| (relative: over the larger magnitude).', '']
    L += ros_comparison_table(runs)
    L += ['', '## Runs', '', '| run | case | duration [s] | control steps | s, u from '
          '| domain | wall time [s] | bag |', '|---|---|---|---|---|---|---|---|']
    for r in runs:
        L.append(f'| {r.label} | {r.case.label} | {r.duration:g} | {r.steps} | {r.source} | '
                 f'{r.domain_id} | {r.wall_s:.1f} | `{r.bag.name}` |')
    retried = [r for r in runs if r.retried]
    L += ['', f'Runs whose first attempt was discarded and run again: {len(retried)}'
          + (':' if retried else '.')]
    L += [f"- {r.label}: {r.retried} (the first attempt's bag and logs: "
          f'`{r.bag.name}-failed`)' for r in retried]
    if figs:
        L += ['', '## Figures (from the bags)', '']
        for name, cap in figs:
            L += [f'**{cap}**', '', f'![{cap}](figures_ros/{name})', '']
    return '\n'.join(L) + '\n'


def run_ros_experiment(out: Path, bags: Path, cases: Sequence[Case], conditions: Sequence[str],
                       seeds: int, dt: float, durations: dict[str, float], limits_off: bool,
                       base: Path, domains: Sequence[int], command: str,
                       progress: bool = True) -> tuple[Path, list[RosRun]]:
    """Run every condition x case x seed as a lockstep ROS run; write the report."""
    t_start = time.perf_counter()
    bags.mkdir(parents=True, exist_ok=True)
    plan = []
    for cond in conditions:
        sel = [c for c in cases if cond == 'condition2' or c.law == 'proposed']
        plan += [(cond, c, s) for c in sel for s in range(seeds)]
    if not plan:
        msg = '--ros: nothing to run (Condition 1 runs only the cases with law (21))'
        raise BadInputError(msg)
    runs: list[RosRun] = []
    for i, (cond, case, seed) in enumerate(plan):
        if progress:
            print(f'[{i + 1}/{len(plan)}] {cond} {case.key} seed {seed}: '
                  f'{durations[cond]:g} s lockstep run', flush=True)
        domain = domains[i % len(domains)]
        try:
            runs.append(ros_run(bags, cond, case, seed, durations[cond], dt, limits_off, base,
                                domain))
        except RuntimeError as exc:
            # one more attempt, on the next domain; the report lists the discarded attempt
            first = bags / f'{cond}-{case.key}-s{seed}'
            kept = first.with_name(first.name + '-failed')
            for suffix in ('', '.yaml', '.log', '_logs'):
                src = Path(str(first) + suffix)
                if src.exists():
                    src.rename(Path(str(kept) + suffix))
            domain = domains[(i + 1) % len(domains)]
            if progress:
                print(f'  attempt failed ({exc}); kept as {kept.name}; again on domain '
                      f'{domain}', flush=True)
            run = ros_run(bags, cond, case, seed, durations[cond], dt, limits_off, base, domain)
            run.retried = str(exc).splitlines()[0]
            runs.append(run)
    out.mkdir(parents=True, exist_ok=True)
    figs = _ros_figures(out, runs)
    wall = time.perf_counter() - t_start
    text = ros_report(runs, figs, command, seeds, dt, limits_off, domains, wall, base, bags)
    path = out / 'ros_reproduction.md'
    path.write_text(text)
    return path, runs


def _main_ros(args: argparse.Namespace, out: Path, scale: float, td: float | None) -> int:
    from smc_tracker.tools.run_graph import find_config, pick_domain_id
    by_key = {c.key: c for c in CASES}
    keys = list(args.cases or ROS_DEFAULT_CASES)
    if keys == ['all']:
        keys = list(by_key)
    bad = [k for k in keys if k not in by_key]
    if bad:
        msg = f'--cases: unknown {", ".join(bad)}; valid: all, {", ".join(by_key)}'
        raise BadInputError(msg)
    base = Path(args.config) if args.config else find_config()
    if not base.is_file():
        msg = f'--config: file {str(base)!r} does not exist'
        raise BadConfigError(msg)
    conds = {'condition1': condition1(), 'condition2': condition2()}
    durations = {k: (td if td is not None else scale * float(v.duration))
                 for k, v in conds.items()}
    domains = list(args.domain_id) if args.domain_id else [pick_domain_id(None)]
    for d in domains:
        pick_domain_id(d)  # range check
    bags = Path(args.bags) if args.bags else out / 'ros_bags'
    command = f'smc-tracker experiment --ros --out {args.out} --seeds {args.seeds}'
    if args.cases:
        command += ' --cases ' + ' '.join(args.cases)
    if list(args.conditions) != ['condition1', 'condition2']:
        command += ' --conditions ' + ' '.join(args.conditions)
    if args.limits != 'on':
        command += f' --limits {args.limits}'
    if args.dt != 0.01:
        command += f' --dt {args.dt:g}'
    if scale != 1.0:
        command += f' --duration-scale {scale:g}'
    if td is not None:
        command += f' --test-duration {td:g}'
    if args.config:
        command += f' --config {args.config}'
    if args.bags:
        command += f' --bags {args.bags}'
    command += ' --domain-id ' + ' '.join(map(str, domains))
    try:
        path, runs = run_ros_experiment(out, bags, [by_key[k] for k in keys], args.conditions,
                                        args.seeds, args.dt, durations, args.limits == 'off',
                                        base, domains, command)
    except OSError as exc:
        msg = f'--out / --bags: cannot write: {exc}'
        raise BadInputError(msg) from None
    except RuntimeError as exc:
        print(f'smc-tracker experiment --ros: error: {exc}', file=sys.stderr)
        return 1
    print(f'wrote {path} and {out / "figures_ros"}/ (bags in {bags}); largest relative '
          f'difference bag vs offline: {max_rel_difference(runs):.2e}')
    return 0


def main(args: argparse.Namespace) -> int:
    """Run ``smc-tracker experiment``; returns the exit code."""
    ros_mode = bool(getattr(args, 'ros', False))
    if args.seeds is None:
        args.seeds = 1 if ros_mode else 20
    if args.dt is None:
        args.dt = 0.01 if ros_mode else 0.001
    if args.seeds < 1:
        msg = f'--seeds must be an integer >= 1, got {args.seeds}'
        raise BadInputError(msg)
    if not (math.isfinite(args.dt) and 0.0 < args.dt <= 0.01):
        msg = f'--dt must be in (0, 0.01] [s], got {args.dt!r}'
        raise BadInputError(msg)
    scale = float(getattr(args, 'duration_scale', 1.0))
    if not (math.isfinite(scale) and scale > 0.0):
        msg = f'--duration-scale must be a finite number > 0, got {scale!r}'
        raise BadInputError(msg)
    td = args.test_duration
    if td is not None and not (math.isfinite(td) and td > 10 * args.dt):
        msg = f'--test-duration must be > 10 dt [s], got {td!r}'
        raise BadInputError(msg)
    if not str(args.out).strip():
        msg = f'--out needs a directory, got {args.out!r}'
        raise BadInputError(msg)
    out = Path(args.out)
    if ros_mode:
        return _main_ros(args, out, scale, td)
    command = f'smc-tracker experiment --out {args.out} --seeds {args.seeds}'
    if args.dt != 0.001:
        command += f' --dt {args.dt:g}'
    if scale != 1.0:
        command += f' --duration-scale {scale:g}'
    if td is not None:
        command += f' --test-duration {td:g}'
    try:
        path = run_experiment(out, args.seeds, args.dt, td, command, scale)
    except OSError as exc:
        msg = f'--out: cannot write into {str(out)!r}: {exc.strerror}'
        raise BadInputError(msg) from None
    print(f'wrote {path} and {out / "figures"}/')
    return 0
