"""
The report of the offline experiment: the paper's claims beside ours, verdicts, tables.

:func:`offline_report` writes ``experiment.md``: provenance, the claims table
(each claim of the paper, the same quantity measured here per setting, a
verdict argued from the numbers by the rules it states), the metric tables of
every condition and the figure list.
"""

from __future__ import annotations

import datetime
from typing import Sequence

from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.limits import LimitParams
from smc_tracker.core.metrics import (CHATTER_WINDOW, METRIC_KEYS, SETTLE_HEADING,
                                      SETTLE_POSITION)
from smc_tracker.experiment.cases import Case, CASES, DISTURBANCES, PAPER_LAMBDA
from smc_tracker.experiment.measure import (_divergence, _fmt, _FMT_UNITS, _larger,
                                            _num, _stat, _time_verdict, ConditionResult,
                                            summarise)
from smc_tracker.experiment.provenance import provenance_line

__all__ = ['offline_report', 'TRACK_KEYS', 'CTRL_KEYS', 'SETTINGS']


def _table(res: ConditionResult, keys: Sequence[str], cases: Sequence[Case]) -> list[str]:
    head = '| case | ' + ' | '.join(f'{k}' + (f' [{_FMT_UNITS[k]}]' if k in _FMT_UNITS else '')
                                    for k in keys) + ' |'
    lines = [head, '|' + '---|' * (len(keys) + 1)]
    for case in cases:
        ms = res.metrics[case.key]
        lines.append(f'| {case.label} | ' + ' | '.join(summarise(ms, k) for k in keys) + ' |')
    return lines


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


TRACK_KEYS = ('finite', 'diverged_at_s', 'control_period_s', 'reach_band_s1', 'reach_band_s2',
              'reaching_time_first_entry_s', 'worst_segment_reaching_time_s',
              'mean_segment_reaching_time_s', 'segments', 'segments_reached', 'last_band_entry_s',
              'posture_convergence_s', 'posture_bound_s', 'settling_time_s',
              'worst_segment_settling_time_s', 'mean_segment_settling_time_s')
CTRL_KEYS = ('rms_position_error_m', 'steady_rms_position_error_m', 'final_position_error_m',
             'final_heading_error_rad', 'steady_rms_heading_error_rad',
             'chattering_rms_u1_m_s2', 'chattering_rms_u2_rad_s2', 'u_total_variation_per_s',
             'control_effort', 'xe_at_reach_m', 'sign_law_reach_s')


def offline_report(results: dict[tuple[str, str, str], ConditionResult],
                   figs: list[tuple[str, str]], seeds: int, dt: float,
                   durations: dict[str, float], command: str, sim_wall: float, wall: float,
                   bound3: float) -> str:
    """Markdown of ``experiment``: provenance, the claims, every table, the figures."""
    lim = LimitParams.experiment()
    p0 = ControllerParams()
    d0 = DisturbanceParams()
    n_cases = len(CASES) * seeds
    L: list[str] = []
    L += ["# Reproduction of the paper's section 4 (offline simulation)", '',
          'Generated by `smc-tracker experiment`; do not edit by hand (rerun the command).', '',
          f'- command: `{command}`',
          provenance_line(),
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
          '`extra_metrics` in `smc_tracker/experiment/measure.py`. A segment is the time between '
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
