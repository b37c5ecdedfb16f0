"""
The figures of the experiment: the paper's Figs. 3-9 offline, and the same views from bags.

:func:`offline_figures` draws the seed-0 runs of the offline experiment;
:func:`ros_figures` the bags' series of ``--ros`` (matplotlib through
:mod:`smc_tracker.analysis.plotting`, imported on use).
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence, TYPE_CHECKING

from smc_tracker.experiment.cases import CASES
from smc_tracker.experiment.measure import ConditionResult

if TYPE_CHECKING:  # pragma: no cover - types only (ros imports this module)
    from smc_tracker.experiment.ros import RosRun

__all__ = ['offline_figures', 'ros_figures']


def offline_figures(out: Path, results: dict[tuple[str, str, str], ConditionResult]
                    ) -> list[tuple[str, str]]:
    """Write the PNGs (Gaussian disturbance, seed 0); returns (file name, caption) pairs."""
    from smc_tracker.analysis import plotting as pl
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


def ros_figures(out: Path, runs: Sequence[RosRun]) -> list[tuple[str, str]]:
    """Write PNGs from the bags (first seed, cases overlaid per condition) to figures_ros."""
    from smc_tracker.analysis import plotting as pl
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
