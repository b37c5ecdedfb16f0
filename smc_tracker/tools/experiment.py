"""
``smc-tracker experiment``: the paper's section 4 as a report.

Condition 1 (reference at rest at [5, 3, pi/4]) and Condition 2 (the
'complicated line'), robot from [0, 0, 0], over N disturbance seeds, for the
reaching laws (18) sign, (20) power and (21) proposed of the regularised
``smc`` controller, the paper's surface gain lambda = 1 next to the package's
default 2 for law (21), the literal law ``smc-paper`` (lambda = 1, all three
laws) and the baselines ``kanayama`` and ``smc-atan``. Every condition runs
twice: with the package's default actuator limits and with no limits (the
paper has none). One batched :func:`~smc_tracker.core.simulate.simulate` call
per condition and limit setting. Writes ``OUT/experiment.md`` (tables of mean
and spread of every metric, set beside the paper's claims) and
``OUT/figures/*.png`` (the counterparts of the paper's Figs. 3-9).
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
from typing import Any, Callable, Sequence

import numpy as np

from smc_tracker.core.controllers import ControllerParams, LimitParams
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.metrics import METRIC_KEYS, metrics_of_run, REACH_BAND_MIN as REACH_THRESHOLD, rms
from smc_tracker.core.metrics import SETTLE_HEADING, SETTLE_POSITION
from smc_tracker.core.references import condition1, condition2, PiecewiseVelocity
from smc_tracker.core.simulate import RunSpec, simulate

__all__ = ['CASES', 'Case', 'add_arguments', 'main', 'extra_metrics', 'summarise',
           'run_experiment', 'run_ros_experiment', 'ros_run', 'ros_config', 'offline_twin',
           'RosRun', 'ROS_DEFAULT_CASES', 'ROS_KEYS']

PAPER_LAMBDA = 1.0   # [1/s] the surface gain of (15)/(16)
RECOVERY_LIMIT = 3.0  # [s] the requirement after a velocity step


@dataclass(frozen=True)
class Case:
    """One controller configuration of the experiment."""

    key: str
    label: str
    controller: str
    law: str
    lam: float | None = None   # [1/s] lambda1 = lambda2; None = the package default

    def params(self, limits: LimitParams, dt: float) -> ControllerParams:
        """Return the controller parameters of this case."""
        p = ControllerParams(controller=self.controller, law=self.law, limits=limits, dt=dt)
        if self.lam is not None:
            p = p.with_(lambda1=self.lam, lambda2=self.lam)
        return p


_DEF_LAM = ControllerParams().lambda1
CASES: tuple[Case, ...] = (
    Case('smc-sign', f'smc, (18) sign, lambda={_DEF_LAM:g}', 'smc', 'sign'),
    Case('smc-power', f'smc, (20) power, lambda={_DEF_LAM:g}', 'smc', 'power'),
    Case('smc-proposed', f'smc, (21) proposed, lambda={_DEF_LAM:g}', 'smc', 'proposed'),
    Case('smc-proposed-lam1', 'smc, (21) proposed, lambda=1 (paper)', 'smc', 'proposed',
         PAPER_LAMBDA),
    Case('paper-sign', 'smc-paper (literal), (18) sign, lambda=1', 'smc-paper', 'sign',
         PAPER_LAMBDA),
    Case('paper-power', 'smc-paper (literal), (20) power, lambda=1', 'smc-paper', 'power',
         PAPER_LAMBDA),
    Case('paper-proposed', 'smc-paper (literal), (21) proposed, lambda=1', 'smc-paper',
         'proposed', PAPER_LAMBDA),
    Case('kanayama', 'kanayama (1990)', 'kanayama', 'proposed'),
    Case('smc-atan', f'smc-atan, surface (12), (21) proposed, lambda={_DEF_LAM:g}',
         'smc-atan', 'proposed'),
)

EXTRA_KEYS = ('first_reach_s', 'first_settle_s', 'steady_rms_heading_error_rad',
              'worst_step_recovery_s')
_FMT_UNITS = {
    'reaching_time_s': 's', 'settling_time_s': 's', 'rms_position_error_m': 'm',
    'steady_rms_position_error_m': 'm', 'final_position_error_m': 'm',
    'final_heading_error_rad': 'rad', 'chattering_index': '1/s (u units)',
    'control_effort': 'u^2 s', 'first_reach_s': 's', 'first_settle_s': 's',
    'steady_rms_heading_error_rad': 'rad', 'worst_step_recovery_s': 's',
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
                     help="actuator limits of --ros: on = the package's defaults (default), "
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


def _first_true(t: np.ndarray, ok: np.ndarray) -> float | None:
    idx = np.flatnonzero(ok)
    return float(t[idx[0]] - t[0]) if len(idx) else None


def extra_metrics(run: dict[str, Any], steps: Sequence[float], t_end: float) -> dict[str, Any]:
    """
    Compute the metrics that the paper's claims need, beyond ``METRIC_KEYS``.

    ``first_reach_s``: first time [s] at which |s1| and |s2| are both below
    the reaching threshold (the paper's 'reaching time'; the project's
    ``reaching_time_s`` asks them to stay there). ``first_settle_s``: first
    time the position error < 0.05 m and |theta_e| < 0.05 rad.
    ``steady_rms_heading_error_rad``: RMS of theta_e over the second half of
    the run. ``worst_step_recovery_s``: for each velocity step t_k of the
    reference (window [t_k, t_k+1)), the time after t_k from which the
    position error stays below 0.05 m to the end of the window; the largest
    over the steps; None if some window never recovers (or no steps).
    All None/partial up to the divergence for a diverged run.
    """
    t = np.asarray(run['t'])[:-1]
    xe, ye, the = (np.asarray(run[k]) for k in ('xe', 'ye', 'the'))
    s1, s2 = np.asarray(run['s1']), np.asarray(run['s2'])
    fin = np.isfinite(xe) & np.isfinite(ye) & np.isfinite(the) & np.isfinite(s1) \
        & np.isfinite(s2)
    n = int(np.argmin(fin)) if not fin.all() else len(t)
    t, xe, ye, the, s1, s2 = (a[:n] for a in (t, xe, ye, the, s1, s2))
    out: dict[str, Any] = dict.fromkeys(EXTRA_KEYS)
    if n == 0:
        return out
    pe = np.hypot(xe, ye)
    out['first_reach_s'] = _first_true(t, (np.abs(s1) < REACH_THRESHOLD)
                                       & (np.abs(s2) < REACH_THRESHOLD))
    out['first_settle_s'] = _first_true(t, (pe < SETTLE_POSITION)
                                        & (np.abs(the) < SETTLE_HEADING))
    half = t >= t[0] + 0.5 * (t[-1] - t[0])
    out['steady_rms_heading_error_rad'] = rms(t[half], the[half])
    if steps and n == len(np.asarray(run['t'])[:-1]):
        worst = 0.0
        bounds = list(steps) + [t_end]
        for a, b in zip(bounds[:-1], bounds[1:]):
            win = (t >= a) & (t < b)
            if not win.any():
                continue
            tw, ok = t[win], pe[win] < SETTLE_POSITION
            if not ok[-1]:
                return out
            bad = np.flatnonzero(~ok)
            rec = 0.0 if len(bad) == 0 else float(tw[bad[-1] + 1] - a)
            worst = max(worst, rec)
        out['worst_step_recovery_s'] = worst
    return out


def _clean(v: Any) -> float | None:
    if v is None or isinstance(v, bool):
        return None
    v = float(v)
    return v if math.isfinite(v) else None


# metrics reported for a diverged run too (they are measured before the divergence)
BEFORE_DIVERGENCE = ('finite', 'diverged_at_s', 'first_reach_s', 'first_settle_s')


def _values(metrics: Sequence[dict[str, Any]], key: str) -> list[float]:
    """Finite values of ``key``; runs that diverged count only for BEFORE_DIVERGENCE keys."""
    use = [m for m in metrics if m['finite'] or key in BEFORE_DIVERGENCE]
    return [x for x in (_clean(m.get(key)) for m in use) if x is not None]


def summarise(metrics: Sequence[dict[str, Any]], key: str) -> str:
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
    """Metrics and the seed-0 runs of one condition and limit setting."""

    condition: str
    limits_name: str
    metrics: dict[str, list[dict[str, Any]]]
    runs0: dict[str, dict[str, Any]]
    wall_s: float


def run_condition(name: str, traj: PiecewiseVelocity, duration: float, limits: LimitParams,
                  limits_name: str, seeds: int, dt: float,
                  cases: Sequence[Case] = CASES) -> ConditionResult:
    """One batched simulate call: every case x every seed."""
    specs: list[RunSpec] = []
    for case in cases:
        p = case.params(limits, dt)
        specs += [RunSpec(params=p, initial_pose=(0.0, 0.0, 0.0),
                          disturbance=DisturbanceParams(seed=s)) for s in range(seeds)]
    t0 = time.perf_counter()
    with np.errstate(all='ignore'):
        res = simulate(traj, specs, duration, dt)
        steps = [e for e in (s[0] for s in traj.segments[:-1]) if e < duration]
        if name == 'condition1':
            steps = []
        metrics: dict[str, list[dict[str, Any]]] = {}
        runs0: dict[str, dict[str, Any]] = {}
        for ci, case in enumerate(cases):
            ms = []
            for s in range(seeds):
                run = res.run(ci * seeds + s)
                m = metrics_of_run(run)
                m.update(extra_metrics(run, steps, duration))
                ms.append(m)
                if s == 0:
                    runs0[case.key] = {k: (np.array(v) if isinstance(v, np.ndarray) else v)
                                       for k, v in run.items()}
            metrics[case.key] = ms
    return ConditionResult(name, limits_name, metrics, runs0, time.perf_counter() - t0)


def _table(res: ConditionResult, keys: Sequence[str], cases: Sequence[Case]) -> list[str]:
    head = '| case | ' + ' | '.join(f'{k}' + (f' [{_FMT_UNITS[k]}]' if k in _FMT_UNITS else '')
                                    for k in keys) + ' |'
    lines = [head, '|' + '---|' * (len(keys) + 1)]
    for case in cases:
        ms = res.metrics[case.key]
        lines.append(f'| {case.label} | ' + ' | '.join(summarise(ms, k) for k in keys) + ' |')
    return lines


def _mean(res: ConditionResult, case: str, key: str) -> float | None:
    vals = _values(res.metrics[case], key)
    return float(np.mean(vals)) if vals else None


def _divergence(res: ConditionResult, case: str) -> str:
    """'' if every run stayed finite, else 'k/N diverged (t = a–b s)'."""
    ms = res.metrics[case]
    div = [m['diverged_at_s'] for m in ms if not m['finite']]
    if not div:
        return ''
    return f'{len(div)}/{len(ms)} diverged (t = {min(div):.2f}–{max(div):.2f} s)'


def _fmt(x: float | None, unit: str = '') -> str:
    return 'none' if x is None else f'{_num(x)}{unit}'


def _claims(results: dict[tuple[str, str], ConditionResult], seeds: int) -> list[str]:
    """Table: the paper's claims (PAPER-NOTES section 5) beside what was measured."""
    lines = ['| case | paper claims | measured, limits off (paper setting) | '
             'measured, default limits |', '|---|---|---|---|']

    def both(fn: Callable[[ConditionResult], str], cond: str) -> str:
        return ' | '.join(fn(results[(cond, lim)]) for lim in ('off', 'on'))

    def c1(r: ConditionResult) -> str:
        out = []
        for key in ('smc-proposed', 'smc-proposed-lam1', 'paper-proposed'):
            ms = r.metrics[key]
            fin = sum(1 for m in ms if m['finite'])
            fe = _fmt(_mean(r, key, 'final_position_error_m'), ' m')
            fh = _fmt(_mean(r, key, 'final_heading_error_rad'), ' rad')
            out.append(f'{key}: final position error {fe}, heading {fh} ({fin}/{len(ms)} finite)')
        return '<br>'.join(out)

    lines.append('| Condition 1, (21) | starts at the origin and reaches [5, 3, pi/4] exactly | '
                 + both(c1, 'condition1') + ' |')
    for law, claim in (('sign', 'about 6.8 s to converge, severe chattering'),
                       ('power', 'about 1.0 s, but heading error remains after convergence'),
                       ('proposed', 'about 1.0 s, no large chattering, no heading error')):
        def c2(r: ConditionResult, law: str = law) -> str:
            out = []
            keys = [f'smc-{law}', f'paper-{law}']
            if law == 'proposed':
                keys.append('smc-proposed-lam1')
            for key in keys:
                ms = r.metrics[key]
                fin = sum(1 for m in ms if m['finite'])
                if fin == 0:
                    out.append(f'{key}: {_divergence(r, key)}')
                    continue
                dv = _divergence(r, key)
                out.append(f'{key}: ' + (f'**{dv}**; finite runs: ' if dv else '')
                           + f'first reach {_fmt(_mean(r, key, "first_reach_s"), " s")}, '
                           f'first settle {_fmt(_mean(r, key, "first_settle_s"), " s")}, '
                           f'chattering {_fmt(_mean(r, key, "chattering_index"))}, '
                           'steady RMS heading '
                           f'{_fmt(_mean(r, key, "steady_rms_heading_error_rad"), " rad")}')
            return '<br>'.join(out)
        num = {'sign': '(18)', 'power': '(20)', 'proposed': '(21)'}[law]
        lines.append(f'| Condition 2, {num} {law} | {claim} | ' + both(c2, 'condition2') + ' |')
    lines.append('')
    lines.append(f'Means over {seeds} seeds. "first reach" = first time |s1|, |s2| < '
                 f'{REACH_THRESHOLD} (the paper\'s reaching time); "first settle" = first time '
                 f'position error < {SETTLE_POSITION} m and |theta_e| < {SETTLE_HEADING} rad.')
    return lines


def _verdicts(results: dict[tuple[str, str], ConditionResult]) -> list[str]:
    """Plain sentences: where the measurements agree with, and differ from, the paper."""
    out = []
    for lim, lname in (('off', 'limits off'), ('on', 'default limits')):
        r1, r2 = results[('condition1', lim)], results[('condition2', lim)]
        fe = _mean(r1, 'smc-proposed', 'final_position_error_m')
        fh = _mean(r1, 'smc-proposed', 'final_heading_error_rad')
        ok = fe is not None and fh is not None and fe < 0.01 and fh < 0.02
        out.append(f'- Condition 1, {lname}: `smc` with law (21) ends {_fmt(fe, " m")} from '
                   f'[5, 3, pi/4] with heading error {_fmt(fh, " rad")} (mean): '
                   + ('agrees with the claim (within 1 cm / 0.02 rad).' if ok else
                      '**differs** from the claim (not within 1 cm / 0.02 rad).'))
        fh_p = _mean(r1, 'paper-proposed', 'final_heading_error_rad')
        fe_p = _mean(r1, 'paper-proposed', 'final_position_error_m')
        fin_p = sum(1 for m in r1.metrics['paper-proposed'] if m['finite'])
        n_p = len(r1.metrics['paper-proposed'])
        out.append(f'  The literal law (`smc-paper`, (21)): {fin_p}/{n_p} runs finite'
                   f', final position error {_fmt(fe_p, " m")}, final heading error '
                   f'{_fmt(fh_p, " rad")}.')
        reach = {law: _mean(r2, f'smc-{law}', 'first_reach_s')
                 for law in ('sign', 'power', 'proposed')}
        chat = {law: _mean(r2, f'smc-{law}', 'chattering_index')
                for law in ('sign', 'power', 'proposed')}
        head = {law: _mean(r2, f'smc-{law}', 'steady_rms_heading_error_rad')
                for law in ('sign', 'power', 'proposed')}
        claim_reach = {'sign': 6.8, 'power': 1.0, 'proposed': 1.0}
        parts = []
        for law in ('sign', 'power', 'proposed'):
            m = reach[law]
            if m is None:
                parts.append(f'({law}) never reaches the surface: **differs** from '
                             f'~{claim_reach[law]} s')
                continue
            agree = 0.5 * claim_reach[law] <= m <= 1.5 * claim_reach[law]
            parts.append(f"({law}) first reaches the surface at {_num(m)} s vs the paper's "
                         f'~{claim_reach[law]} s: ' + ('agrees (within ±50 %)' if agree
                                                       else '**differs**'))
        out.append(f'- Condition 2, {lname}, `smc`: ' + '; '.join(parts) + '.')
        if lim == 'on':
            run = r2.runs0['smc-proposed']
            t = np.asarray(run['t'])[:-1]
            early = t < 3.0
            v = np.asarray(run['state'])[:-1, 3]
            at_max = float(np.mean(v[early] > 0.99 * LimitParams().v_max)) if early.any() else 0.0
            k3 = int(np.searchsorted(t, 3.0))
            if k3 < len(t):
                pe3 = float(np.hypot(run['xe'][k3], run['ye'][k3]))
                out.append(f'  Why later with limits: in seed 0 of (21) the robot drives at '
                           f'|v| >= 99 % of v_max = {LimitParams().v_max:g} m/s for '
                           f'{100 * at_max:.0f} % of t < 3 s and is still {pe3:.2f} m behind '
                           'at t = 3 s: it cannot catch the 5 m/s reference before the reference '
                           'slows down, so no law reaches the surface before t = 3 s.')
        for rr, cname in ((r1, 'Condition 1'), (r2, 'Condition 2')):
            for case in CASES:
                dv = _divergence(rr, case.key)
                if dv and not case.key.startswith('paper-'):
                    out.append(f'  **{cname}, {lname}: {case.label}: {dv}** (a regularised '
                               'or baseline controller; the means above and in the tables '
                               'exclude the diverged runs except for first reach/settle).')
        if None not in chat.values():
            ch = {k: float(v) for k, v in chat.items() if v is not None}
            order = sorted(ch, key=ch.__getitem__)
            out.append(f'  Chattering index: sign {_num(ch["sign"])}, power {_num(ch["power"])}, '
                       f'proposed {_num(ch["proposed"])} (lowest: {order[0]}). The sign law '
                       'chatters most: ' + ('agrees.' if order[-1] == 'sign' else '**differs**.')
                       + (' The proposed law chatters less than the power law: agrees.'
                          if ch['proposed'] < ch['power'] else
                          ' The proposed law does **not** chatter less than the power law '
                          '(the paper implies it does).'))
        if None not in head.values():
            hd = {k: float(v) for k, v in head.items() if v is not None}
            out.append(f'  Steady RMS heading error: sign {_num(hd["sign"])}, power '
                       f'{_num(hd["power"])}, proposed {_num(hd["proposed"])} rad. '
                       + ('Power leaves more heading error than proposed: agrees with the claim.'
                          if hd['power'] > hd['proposed'] else 'Power does **not** leave more '
                          'heading error than proposed: differs from the claim.'))
        div = [(c, [m['diverged_at_s'] for m in r2.metrics[c] if not m['finite']])
               for c in ('paper-sign', 'paper-power', 'paper-proposed')]
        txt = ', '.join(f'{c}: {len(d)}/{len(r2.metrics[c])} diverged'
                        + (f' (t = {min(d):.2f}–{max(d):.2f} s)' if d else '') for c, d in div)
        out.append(f'  The literal law on Condition 2: {txt}.')
    return out


def _figures(out: Path, results: dict[tuple[str, str], ConditionResult]) -> list[tuple[str, str]]:
    """Write the PNGs; returns (file name, caption) pairs."""
    from smc_tracker.tools import plotting as pl
    figs: list[tuple[str, str]] = []
    fd = out / 'figures'
    lab = {c.key: c.label for c in CASES}

    def add(name: str, caption: str) -> str:
        figs.append((name, caption))
        return str(fd / name)

    for lim, lname in (('off', 'limits off (paper setting)'), ('on', 'default limits')):
        r1, r2 = results[('condition1', lim)], results[('condition2', lim)]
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
    """Run every condition x limit setting, write the report; returns its path."""
    t_start = time.perf_counter()
    conds = {'condition1': condition1(), 'condition2': condition2()}
    durations = {k: (test_duration if test_duration is not None
                     else duration_scale * float(v.duration))
                 for k, v in conds.items()}
    results: dict[tuple[str, str], ConditionResult] = {}
    for lim, limits in (('on', LimitParams()), ('off', LimitParams.off())):
        for name, traj in conds.items():
            results[(name, lim)] = run_condition(name, traj, durations[name], limits, lim,
                                                 seeds, dt)
    sim_wall = time.perf_counter() - t_start
    out.mkdir(parents=True, exist_ok=True)
    figs = _figures(out, results)
    wall = time.perf_counter() - t_start
    with np.errstate(all='ignore'):
        text = _report(results, figs, seeds, dt, durations, command, sim_wall, wall)
    path = out / 'experiment.md'
    path.write_text(text)
    return path


def _report(results: dict[tuple[str, str], ConditionResult], figs: list[tuple[str, str]],
            seeds: int, dt: float, durations: dict[str, float], command: str,
            sim_wall: float, wall: float) -> str:
    lim = LimitParams()
    p0 = ControllerParams()
    d0 = DisturbanceParams()
    L: list[str] = []
    L += ["# Reproduction of the paper's section 4 (offline simulation)", '',
          'Generated by `smc-tracker experiment`; do not edit by hand (rerun the command).', '',
          f'- command: `{command}`',
          f'- git commit: `{_git("rev-parse", "HEAD")}` '
          f'(`git describe --always --dirty`: `{_git("describe", "--always", "--dirty")}`; '
          f'tracked files modified in the working tree: {_dirty()})',
          f'- date (UTC): {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M}',
          f'- wall time: {wall:.1f} s ({sim_wall:.1f} s simulation, '
          f'{len(results)} batched `simulate` calls of {len(CASES) * seeds} runs each)',
          f'- seeds: {seeds} per case (disturbance seeds 0..{seeds - 1}); dt = {dt * 1e3:g} ms '
          '(RK4, control at every step)',
          f'- durations: Condition 1 {durations["condition1"]:g} s, Condition 2 '
          f'{durations["condition2"]:g} s',
          '- robot starts at [0, 0, 0] at rest; reference starts at [5, 3, pi/4]; Condition 2 '
          'w_r on [3, 7.7) s = -0.5 rad/s (the digit is lost in the text; PAPER-NOTES sec. 1)',
          f'- gains (section 4): k1 = k2 = {p0.k1:g}, alpha = {p0.alpha:g}, beta = {p0.beta:g}, '
          f'gamma = {p0.gamma:g}, P = {p0.p:g}, alpha = {p0.alpha_power:g} for (20); robust '
          f'gains l1 = l2 = {p0.l1:g} (> the stated bound 0.5)',
          f'- surface gain lambda (s = d/dt e + lambda e): package default {p0.lambda1:g}, '
          "the paper's (15)/(16) have 1; rows say which",
          f'- `smc` regularisation: aim point d = {p0.lookahead_time:g} s x |v_r| ahead '
          f'(filter {p0.lookahead_filter:g} s), arrival radius {p0.arrival_radius:g} m, '
          f'|det| floor {p0.det_min:g} (see docs/design.md); `smc-paper` has none of these',
          f'- disturbance: f_i ~ N(0, {d0.variance:g}) per component, a new sample every '
          f'{d0.period * 1e3:g} ms, unbounded (clip {d0.clip:g})',
          f'- default limits: |v| <= {lim.v_max:g} m/s, |w| <= {lim.w_max:g} rad/s, '
          f'|vdot| <= {lim.vdot_max:g} m/s^2, |wdot| <= {lim.wdot_max:g} rad/s^2, '
          f'|tau| <= {lim.tau_max:g} N m per wheel; "limits off" = none (the paper\'s setting)',
          '']
    L += ["## The paper's claims beside the measurements", '']
    L += _claims(results, seeds)
    L += ['', '## Where the results agree with or differ from the paper', '',
          'Generated from the numbers above by fixed rules (a time "agrees" within ±50 % of '
          'the paper\'s; "exactly" = within 1 cm and 0.02 rad).', '']
    L += _verdicts(results)
    L += ['', 'By construction (not measured): the paper gives no robot parameters, integration '
          'step, disturbance sampling period or actuator limits; the values above are the '
          "package's choices. The `smc` rows are not the paper's law: they aim ahead of the "
          'reference, switch to theta_r inside the arrival radius and floor the determinant of '
          'the 2x2 acceleration solve; `smc-paper` rows are the literal law (with the coupled '
          'derivative terms of (28) solved exactly, which the paper leaves implicit).', '']
    L += ['## Tables', '',
          'Each cell: mean ± sample standard deviation over the seeds for which the metric '
          'exists; "(n/N)" when it exists for only n of the N runs (a run that never settles '
          'has no settling time; a diverged run counts only for finite, diverged_at_s, '
          'first_reach_s and first_settle_s, which precede the divergence); "—" when it '
          'exists for none. `diverged_at_s`: range of divergence times. Metric definitions: '
          '`smc_tracker/core/metrics.py` and `extra_metrics` in '
          '`smc_tracker/tools/experiment.py` (first_reach_s: first time |s1|, |s2| < '
          f'{REACH_THRESHOLD}; first_settle_s: first time position error < {SETTLE_POSITION} m '
          f'and |theta_e| < {SETTLE_HEADING} rad; steady_rms_heading_error_rad: RMS of theta_e '
          'over the second half; worst_step_recovery_s: Condition 2, the largest time after a '
          'velocity step (3, 7.7, 10, 15 s) until the position error stays < 5 cm within that '
          'segment). For `kanayama` the "surfaces" are its velocity errors.', '']
    track = ['finite', 'diverged_at_s', 'first_reach_s', 'reaching_time_s', 'first_settle_s',
             'settling_time_s', 'rms_position_error_m', 'steady_rms_position_error_m']
    ctrl = ['final_position_error_m', 'final_heading_error_rad', 'steady_rms_heading_error_rad',
            'worst_step_recovery_s', 'chattering_index', 'control_effort']
    for cond, cname in (('condition1', 'Condition 1 (reference at rest)'),
                        ('condition2', 'Condition 2 (complicated line)')):
        for lim_key, lname in (('off', 'limits off (paper setting)'), ('on', 'default limits')):
            r = results[(cond, lim_key)]
            keys_c = [k for k in ctrl
                      if not (cond == 'condition1' and k == 'worst_step_recovery_s')]
            L += [f'### {cname}, {lname}', '']
            L += _table(r, track, CASES) + ['']
            L += _table(r, keys_c, CASES) + ['']
    L += ['## Figures', '']
    for name, cap in figs:
        L += [f'**{cap}**', '', f'![{cap}](figures/{name})', '']
    assert set(METRIC_KEYS) <= set(track + ctrl)
    return '\n'.join(L)


# ---------------------------------------------------------------- --ros: from bags of ROS runs

ROS_DEFAULT_CASES = ('smc-sign', 'smc-power', 'smc-proposed')
ROS_KEYS = METRIC_KEYS + ('first_reach_s', 'first_settle_s')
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
    ros: dict[str, Any]
    offline: dict[str, Any]
    series: dict[str, Any]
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
        raise ValueError(msg)

    def block(node: str) -> dict[str, Any]:
        key = next((k for k in data if str(k).lstrip('/') == node), node)
        data.setdefault(key, {}).setdefault('ros__parameters', {})
        return data[key]['ros__parameters']

    ref, ctl, rob = block('reference_publisher'), block('smc_controller'), block('sim_robot')
    ref.update(trajectory=condition, duration=float(duration), dt=float(dt))
    ctl.update(controller=case.controller, law=case.law, dt=float(dt))
    if case.lam is not None:
        ctl.update(lambda1=float(case.lam), lambda2=float(case.lam))
    if limits_off:
        for name in ('v_max', 'w_max', 'vdot_max', 'wdot_max', 'tau_max'):
            ctl[f'limits.{name}'] = 0.0
    rob.update({'dt': float(dt), 'disturbance.seed': int(seed)})
    # nested keys ('limits': {'v_max': ...}) and flat ones ('limits.v_max') must not both exist
    for blk in (ref, ctl, rob):
        for k in [k for k, v in blk.items() if isinstance(v, dict)]:
            for sub, val in blk.pop(k).items():
                blk.setdefault(f'{k}.{sub}', val)
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return out


def _with_end(series: dict[str, Any], dt: float) -> dict[str, Any]:
    """Shape a bag's series for :func:`extra_metrics` (``t`` one sample longer)."""
    run = dict(series)
    t = np.asarray(series['t'])
    run['t'] = np.append(t, t[-1] + dt) if len(t) else t
    return run


def _condition_steps(condition: str, duration: float) -> list[float]:
    if condition != 'condition2':
        return []
    return [e for e in (seg[0] for seg in condition2().segments[:-1]) if e < duration]


def offline_twin(config: Path, duration: float) -> dict[str, Any]:
    """
    Metrics of the offline run of a ROS run's parameter file.

    ``simulate(..., backend='scalar', yaw_through_quaternion=True)``: the
    nodes' arithmetic, headings through the messages' quaternions.
    """
    from smc_tracker.core.config import load_config
    cfg = load_config(config)
    spec = RunSpec(cfg.controller, cfg.initial_pose, cfg.initial_velocity, cfg.disturbance)
    with np.errstate(all='ignore'):
        run = simulate(cfg.trajectory, [spec], duration, cfg.dt, backend='scalar',
                       yaw_through_quaternion=True).run(0)
        m = metrics_of_run(run)
        m.update(extra_metrics(run, _condition_steps(cfg.trajectory_name, duration), duration))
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
        raise ValueError(msg)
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
    ros = dict(res['metrics'])
    with np.errstate(all='ignore'):
        ros.update(extra_metrics(_with_end(res['series'], dt),
                                 _condition_steps(condition, duration), duration))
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
                fn(fd / name, series, labs, title=cap, torques=all('tau_r' in x for x in series))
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
          + ("off (the paper's setting)" if limits_off else "the package's defaults"),
          '- measured from each bag by the analyze code (`analyze.analyze_bags(bag, '
          'duration=D)`, as `smc-tracker analyze BAG --duration D`): the control steps '
          'stamped in [t0, t0 + D), s1, s2, u1, u2 from `controller_state`; the offline twin '
          "of the same parameter file: `simulate(..., backend='scalar', "
          'yaw_through_quaternion=True)`, measured by `metrics_of_run`; first_reach_s and '
          'first_settle_s by `extra_metrics` on both',
          '']
    L += ['## Bags against the offline simulation', '',
          f'Largest relative difference over every run and metric: **{worst:.2e}** '
          + ('(they agree, as lockstep promises).' if worst <= 1e-9 else
             '(**they do not agree to 1e-9**).'), '']
    c2 = [r for r in runs if r.condition == 'condition2']
    if c2:
        res = [{'bag': str(r.bag), 'metrics': r.ros} for r in c2]
        L += ["## Condition 2: the paper's claims beside the bags", '',
              'The table of `smc-tracker analyze --report` (`analyze.paper_table`) over the '
              'Condition 2 bags:', '']
        L += analyze.paper_table(res, [f'{r.label} ({r.case.label})' for r in c2])
        L += ['', 'First reach (first time |s1|, |s2| < '
              f'{REACH_THRESHOLD}, the paper\'s "reaching time") from the bags: '
              + ', '.join(f'{r.case.key} seed {r.seed}: '
                          f'{_fmt(_clean(r.ros["first_reach_s"]), " s")}' for r in c2) + '.', '']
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
          'Metric definitions: `smc_tracker/core/metrics.py`; first_reach_s, first_settle_s: '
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
        raise ValueError(msg)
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
        raise ValueError(msg)
    base = Path(args.config) if args.config else find_config()
    if not base.is_file():
        msg = f'--config: file {str(base)!r} does not exist'
        raise ValueError(msg)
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
        raise ValueError(msg) from None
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
        raise ValueError(msg)
    if not (math.isfinite(args.dt) and 0.0 < args.dt <= 0.01):
        msg = f'--dt must be in (0, 0.01] [s], got {args.dt!r}'
        raise ValueError(msg)
    scale = float(getattr(args, 'duration_scale', 1.0))
    if not (math.isfinite(scale) and scale > 0.0):
        msg = f'--duration-scale must be a finite number > 0, got {scale!r}'
        raise ValueError(msg)
    td = args.test_duration
    if td is not None and not (math.isfinite(td) and td > 10 * args.dt):
        msg = f'--test-duration must be > 10 dt [s], got {td!r}'
        raise ValueError(msg)
    if not str(args.out).strip():
        msg = f'--out needs a directory, got {args.out!r}'
        raise ValueError(msg)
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
        raise ValueError(msg) from None
    print(f'wrote {path} and {out / "figures"}/')
    return 0
