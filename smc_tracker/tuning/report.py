"""Figures and Markdown report of a tune (matplotlib, Agg backend)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

import matplotlib
matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402,I202
import numpy as np  # noqa: E402

__all__ = ['figures', 'markdown']

_DPI = 100


def _save(fig: Any, path: Path) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    return path.name


def figures(out: Path, summary: Mapping[str, Any], train_runs: Mapping[str, Any],
            val_runs: Mapping[str, Any]) -> dict[str, str]:
    """Write the three figures into ``out``; returns {kind: file name}."""
    names: dict[str, str] = {}
    hist = summary['search']['history']
    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    if hist:
        ev = [h[0] for h in hist]
        gen = [h[1] if h[1] is not None else np.nan for h in hist]
        best = [h[2] if h[2] is not None else np.nan for h in hist]
        ax.plot(ev, gen, '.', color='0.6', label='best of each population')
        ax.plot(ev, best, '-', color='C0', label='best so far')
    od = summary['objective_default']['train']
    if od is not None:
        ax.axhline(od, color='C3', ls='--', lw=1.0, label='default gains')
    ax.set_yscale('log')
    ax.set_xlabel('evaluations (candidates)')
    ax.set_ylabel('objective J (train)')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8)
    names['objective'] = _save(fig, out / 'objective_vs_evaluations.png')

    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    for label, runs, col in (('train', train_runs, 'C0'), ('validation', val_runs, 'C2')):
        for gains, idx, mk in (('default', 2, 'o'), ('tuned', 3, 'x')):
            xs, ys = [], []
            for rows in runs.values():
                for t in rows[idx]:
                    if t['feasible']:
                        xs.append(t['chattering'])
                        ys.append(t['steady_position'])
            if xs:
                if gains == 'tuned':
                    ax.scatter(xs, ys, marker=mk, color=col, label=f'{label}, {gains}', s=28)
                else:
                    ax.scatter(xs, ys, marker=mk, facecolors='none', edgecolors=col,
                               label=f'{label}, {gains}', s=28)
    ax.set_xscale('log')
    ax.set_yscale('log')
    unit = summary['objective']['units']['chattering']
    ax.set_xlabel(f'chattering ({summary["objective"]["chattering_measure"]}) [{unit}]')
    ax.set_ylabel('steady RMS position error [m]')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8)
    names['tradeoff'] = _save(fig, out / 'error_vs_chattering.png')

    allruns = [(f'{n} (train)', r) for n, r in train_runs.items()]
    allruns += [(f'{n} (validation)', r) for n, r in val_runs.items()]
    ncol = min(3, len(allruns))
    nrow = int(math.ceil(len(allruns) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.8 * nrow), squeeze=False)
    for ax, (title, rows) in zip(axes.flat, allruns):
        rd, rt = rows[0][0], rows[1][0]
        ax.plot(rd['ref'][:, 1], rd['ref'][:, 2], 'k--', lw=1.0, label='reference')
        ax.plot(rd['state'][:, 0], rd['state'][:, 1], color='C3', lw=1.0, label='default')
        ax.plot(rt['state'][:, 0], rt['state'][:, 1], color='C0', lw=1.0, label='tuned')
        ax.set_title(title, fontsize=9)
        ax.set_aspect('equal', adjustable='datalim')
        ax.grid(True, alpha=0.3)
        ax.set_xlabel('x [m]')
        ax.set_ylabel('y [m]')
    for ax in list(axes.flat)[len(allruns):]:
        ax.axis('off')
    axes.flat[0].legend(fontsize=7)
    names['xy'] = _save(fig, out / 'xy_before_after.png')
    return names


def _f(v: Any, nd: int = 4) -> str:
    if v is None:
        return 'inf (infeasible)'
    if isinstance(v, bool):
        return 'yes' if v else 'no'
    return f'{v:.{nd}g}'


def _table(block: Mapping[str, Any] | None, title: str) -> list[str]:
    if not block:
        return []
    lines = [f'### {title}', '',
             '| trajectory | gains | J | steady RMS pos [m] | RMS pos [m] | steady RMS heading '
             '[rad] | chattering | effort | saturation | feasible |',
             '|---|---|---|---|---|---|---|---|---|---|']
    for name, row in block['trajectories'].items():
        for g in ('default', 'tuned'):
            r = row[g]
            tm = r['terms_mean']
            lines.append(f'| {name} | {g} | {_f(r["objective"])} | {_f(tm["steady_position"])} '
                         f'| {_f(tm["transient_position"])} | {_f(tm["steady_heading"])} '
                         f'| {_f(tm["chattering"])} | {_f(tm["effort"])} '
                         f'| {_f(tm["saturation"])} | {_f(r["feasible"])} |')
    lines += ['', f'objective over the trajectories: default {_f(block["objective_default"])}, '
              f'tuned {_f(block["objective_tuned"])}. Terms: mean over the runs.', '']
    delayed = [(name, row) for name, row in block['trajectories'].items()
               if 'by_delay' in row['tuned']]
    if delayed:
        lines += [f'{title}, a delay at a time (actuation delay in control periods; J of the '
                  'runs at that delay, steady RMS position error their mean):', '',
                  '| trajectory | delay | J default | J tuned | steady RMS pos default [m] '
                  '| steady RMS pos tuned [m] |', '|---|---|---|---|---|---|']
        for name, row in delayed:
            for d, rt in row['tuned']['by_delay'].items():
                rd = row['default']['by_delay'][d]
                lines.append(f'| {name} | {d} | {_f(rd["objective"])} | {_f(rt["objective"])} '
                             f'| {_f(rd["terms_mean"]["steady_position"])} '
                             f'| {_f(rt["terms_mean"]["steady_position"])} |')
        lines.append('')
    return lines


def markdown(summary: Mapping[str, Any], figs: Mapping[str, str]) -> str:
    """Return the report.md text."""
    s = summary['search']
    rate = s['throughput_robot_steps_per_s']
    lines = [
        f'# Tune of `{summary["controller"]}`'
        + (f' (law {summary["law"]})' if summary['law'] else ''), '',
        f'Command: `{summary["command"]}`', '',
        f'Control period dt = {summary["dt_s"]:g} s; train trajectories '
        f'{", ".join(summary["train_trajectories"])} (seeds {summary["seeds"]["train"]}); '
        'validation (held out) '
        + (', '.join(summary['validation_trajectories']) or 'none')
        + (f' (seeds {summary["seeds"]["validation"]})' if summary['validation'] else '')
        + f'; starts {summary["starts"]} (offsets from the reference pose [m, m, rad]).', '',
        '## Objective', '', summary['objective']['text'], '',
        '## Search', '',
        f'CMA-ES, population {s["popsize"]}, seed {s["seed"]}: {s["evaluations"]} evaluations '
        f'in {s["generations"]} batches, {s["elapsed_s"]:.1f} s'
        + (' (interrupted: best so far)' if s['interrupted'] else '') + '; simulation '
        + (f'{rate:.3g}' if rate else 'n/a')
        + f' robot-steps/s at batches of {s["batch_size_runs"]} runs ({s["batching"]}).', '',
        '| gain | default | tuned | box |', '|---|---|---|---|',
    ]
    for name, val in summary['tuned_params'].items():
        lo, hi = summary['search_boxes'][name]
        lines.append(f'| {name} | {summary["default_params"][name]:.6g} | {val:.6g} '
                     f'| [{lo:g}, {hi:g}] |')
    delays = summary.get('delays_steps') or [0]
    if delays == [0]:
        lines += ['', 'The simulated loop applies each command at once (no actuation delay): '
                  'check the gains in real time before relying on them, or tune with '
                  '`--delays 0 1` (docs/tuning.md, "the tuned YAML in the nodes").']
    else:
        lines += ['', f'Every candidate ran at the actuation delays {delays} (control periods: '
                  'the torques computed at step k act from step k + delay), combined with the '
                  'seeds by the aggregate above.']
    lines += ['', '## Results', '']
    lines += _table(summary['train'], 'Train')
    lines += _table(summary['validation'], 'Validation (held out)')
    lines += ['## Figures', '',
              f'![objective against evaluations]({figs["objective"]})', '',
              f'![error against chattering]({figs["tradeoff"]})', '',
              f'![XY paths, default and tuned (seed of the first run, first start)]'
              f'({figs["xy"]})', '']
    return '\n'.join(lines)
