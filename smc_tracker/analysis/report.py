"""
The text of measured bags: their metrics side by side, and the paper-claims report.

:func:`format_side_by_side` is the table ``smc-tracker analyze`` prints;
:func:`paper_report` the markdown of ``--report``: per bag the metrics the
paper's section 4 speaks of next to the claim for the law the label names
(a label or bag name containing sign / power / proposed).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from smc_tracker.analysis.bags import BagResult, MeasuredBag
from smc_tracker.core.controllers import LAWS
from smc_tracker.core.metrics import METRIC_KEYS, METRIC_UNITS

__all__ = ['PAPER_CLAIMS', 'format_side_by_side', 'describe_bag', 'paper_table',
           'paper_report']

# docs/paper.md section 4: Condition 2 claims per reaching law
PAPER_CLAIMS = {
    'sign': 'about 6.8 s to converge, severe chattering',
    'power': 'about 1.0 s, but heading error remains after convergence',
    'proposed': 'about 1.0 s, no large chattering, no heading error',
}


def _fmt(v: Any) -> str:
    if v is None:
        return 'null'
    if isinstance(v, (bool, np.bool_)):
        return 'true' if v else 'false'
    return f'{v:.6g}'


def format_side_by_side(results: Sequence[BagResult], labels: Sequence[str]) -> str:
    """Metrics of several bags as an aligned text table, one column per bag."""
    width = max(len(k) for k in METRIC_KEYS)
    cols = [max(12, len(lab)) for lab in labels]
    head = ' ' * width + '  ' + '  '.join(f'{lab:>{c}}' for lab, c in zip(labels, cols))
    lines = [head]
    for k in METRIC_KEYS:
        vals = '  '.join(f'{_fmt(r["metrics"].get(k)):>{c}}' for r, c in zip(results, cols))
        lines.append(f'{k:<{width}}  {vals}  {METRIC_UNITS.get(k, "")}'.rstrip())
    return '\n'.join(lines)


def describe_bag(res: BagResult, label: str) -> str:
    """One line of what was read from a bag: storage, steps, sources and topics used."""
    run = res['run']
    used = [f'odom={run.odom_topic} ({run.counts.get(run.odom_topic, 0)})',
            f'reference={run.reference_topic} ({run.counts.get(run.reference_topic, 0)})']
    if run.state_topic:
        used.append(f'controller_state={run.state_topic} ({run.counts.get(run.state_topic, 0)})')
    if run.command_topic:
        used.append(f'command={run.command_topic} ({run.counts.get(run.command_topic, 0)})')
    other = sorted(set(run.topics) - {run.odom_topic, run.reference_topic, run.state_topic,
                                      run.command_topic})
    txt = (f'{label}: {run.storage}, {res["samples"]} control steps over '
           f'{res["series"].t[-1] - res["series"].t[0]:.3f} s; s, u: {res["source"]}; '
           f'reference: {run.reference_source}; ' + ', '.join(used))
    if other:
        txt += f'; ignored: {", ".join(other)}'
    return txt


def _law_of(label: str, bag: str) -> str | None:
    for text in (label.lower(), Path(bag).name.lower()):
        hits = [law for law in LAWS if law in text]
        if len(hits) == 1:
            return hits[0]
    return None


def paper_table(results: Sequence[MeasuredBag], labels: Sequence[str]) -> list[str]:
    """Markdown table lines of :func:`paper_report`: one row per bag, with the law's claim."""
    lines = ['| run | law | reaching time, first entry [s] | worst segment reaching time [s] '
             '| chattering RMS u1 [m/s^2] | u total variation [1/s] | final heading error [rad] '
             '| steady RMS position error [m] | paper claim |',
             '|---|---|---|---|---|---|---|---|---|']
    for res, lab in zip(results, labels):
        m = res['metrics']
        law = _law_of(lab, res['bag'])
        claim = PAPER_CLAIMS.get(law or '', '')
        cells = [lab, law or '?'] + [_fmt(m.get(k)) for k in (
            'reaching_time_first_entry_s', 'worst_segment_reaching_time_s',
            'chattering_rms_u1_m_s2', 'u_total_variation_per_s', 'final_heading_error_rad',
            'steady_rms_position_error_m')] + [claim]
        lines.append('| ' + ' | '.join(cells) + ' |')
    return lines


def paper_report(results: Sequence[BagResult], labels: Sequence[str]) -> str:
    """
    Markdown: the paper's section 4 claims next to what the bags measure.

    One row per bag: reaching time (first entry) [s], worst segment reaching
    time [s], chattering RMS of u1 [m/s^2], total variation of u per second,
    final heading error [rad], steady RMS position error [m], and the claim of
    the law the label names (the paper's section 4).
    """
    lines = ['# Paper reproduction from recorded ROS runs', '',
             'Metrics computed by `smc-tracker analyze` from the bags (definitions: '
             '`smc_tracker.core.metrics`).', '']
    lines += paper_table(results, labels)
    lines += ['', 'Bags:', '']
    lines += [f'- {describe_bag(r, lab)}' for r, lab in zip(results, labels)]
    return '\n'.join(lines) + '\n'
