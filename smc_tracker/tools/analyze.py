"""
``smc-tracker analyze``: metrics and figures from recorded bags.

Reads one or more rosbag2 bags (MCAP or sqlite3; a bag directory or its
``.mcap`` / ``.db3`` file) and prints the metrics of each, side by side,
with the keys and definitions of ``smc-tracker simulate --json``
(``core.metrics``), computed from the recorded messages and their stamps:
the posture errors (3) of each odometry sample against the recorded
trajectory (``active_trajectory``) evaluated at its stamp when the bag has
one, else the streamed ``reference`` points interpolated at its stamp (the
point of the same stamp in lockstep), as the output says: the run's one
start either way, so a bag of only ``odom`` and ``reference`` gives the
errors of the controller's ``controller_state``; s1, s2, u1, u2 from
``controller_state`` when the bag has it, else recomputed with the controller
of ``--config`` / ``--controller`` / ``--law``.

``--json OUT``: for one bag exactly the object ``simulate --json`` writes;
for several, an object keyed by bag label. ``--plot DIR``: xy, errors,
surfaces, controls PNGs, the bags overlaid. ``--report OUT.md``: a markdown
table of the bags' metrics next to the paper's claims (section 4) for the
law each bag was recorded with (``--labels`` names them; a label or bag name
containing sign / power / proposed selects the claim).

Topic names default to the package's (relative: ``odom`` also matches
``/robot1/odom``) and can be overridden for bags recorded elsewhere. Errors
(missing topic, truncated bag: :class:`~smc_tracker.errors.BadBagError`; a
bad option: :class:`~smc_tracker.errors.BadInputError`) exit with code 2 and
a message, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any, Sequence, TypedDict

import numpy as np

from smc_tracker.core.controllers import ControllerParams, LAWS
from smc_tracker.core.metrics import METRIC_KEYS, METRIC_UNITS, Metrics, metrics_of_run
from smc_tracker.core.records import RunRecord
from smc_tracker.errors import BadBagError, BadInputError
from smc_tracker.tools import bagio, options
from smc_tracker.tools.simulate_cmd import json_metrics

__all__ = ['add_arguments', 'main', 'analyze_bags', 'BagResult', 'MeasuredBag',
           'format_side_by_side',
           'json_metrics', 'paper_report', 'paper_table', 'PAPER_CLAIMS']

_UNITS = METRIC_UNITS
# the option groups of smc_tracker.tools.options this command has
SHARED = ('controller', 'topics')

# docs/paper.md section 4: Condition 2 claims per reaching law
PAPER_CLAIMS = {
    'sign': 'about 6.8 s to converge, severe chattering',
    'power': 'about 1.0 s, but heading error remains after convergence',
    'proposed': 'about 1.0 s, no large chattering, no heading error',
}


def add_arguments(parser: argparse.ArgumentParser, shared: bool = True) -> None:
    """Options of ``smc-tracker analyze`` (``shared``: with the groups of :data:`SHARED` too)."""
    if shared:
        options.add_groups(parser, SHARED)
    parser.add_argument('bags', nargs='+', metavar='BAG', help='bag directory or .mcap/.db3 file')
    parser.add_argument('--json', metavar='OUT.json', help='write the metrics as JSON')
    parser.add_argument('--plot', metavar='DIR', help='write PNG figures into DIR')
    parser.add_argument('--report', metavar='OUT.md',
                        help='write a markdown table of the metrics next to the paper claims')
    parser.add_argument('--labels', nargs='+', metavar='LABEL',
                        help='one label per bag (default: the bag names)')
    parser.add_argument('--state', default='controller_state',
                        help='controller_state topic (default: controller_state); '
                             "'none' ignores it and recomputes s, u")
    parser.add_argument('--config', metavar='FILE',
                        help='YAML config whose controller recomputes s, u for bags without '
                             'controller_state')
    parser.add_argument('--dt', type=float,
                        help='control period [s] for recomputing (default: the config, else '
                             'the median odometry step of the bag)')
    parser.add_argument('--duration', metavar='S', type=float,
                        help='analyze only the control steps of the first S seconds after the '
                             'run start (stamps in [t0, t0 + S), as an offline run of S s); '
                             'default: the whole bag')
    parser.add_argument('--salvage', action='store_true',
                        help='analyze the readable part of a truncated or corrupt bag')
    parser.add_argument('--progress', action='store_true',
                        help='progress bar on stderr even when it is not a terminal')


class MeasuredBag(TypedDict):
    """A bag and its metrics: what :func:`paper_table` needs of a :class:`BagResult`."""

    bag: str                 # the bag as given
    metrics: Metrics         # core.metrics of its control steps


class BagResult(MeasuredBag):
    """One bag read and measured (:func:`analyze_bags`)."""

    run: bagio.RunData       # its numbers as read (trimmed to --duration)
    series: RunRecord        # the control steps (bagio.as_sim_run), K rows
    source: str              # where s and u come from (``series.source``)
    samples: int             # K, the control steps measured


def controller_params(args: argparse.Namespace) -> ControllerParams:
    """Build the ControllerParams of ``--config``, then ``--controller`` / ``--law`` over it."""
    prm = ControllerParams()
    if getattr(args, 'config', None):
        prm = options.load_config(args.config).controller
    kw: dict[str, Any] = {}
    if getattr(args, 'controller', None):
        kw['controller'] = args.controller
    if getattr(args, 'law', None):
        kw['law'] = args.law
    if getattr(args, 'dt', None) is not None:
        kw['dt'] = args.dt
    try:
        return prm.with_(**kw) if kw else prm
    except ValueError as exc:  # ControllerParams refuses the --dt
        msg = f'--dt: {exc}'
        raise BadInputError(msg) from None


def bag_period(run: bagio.RunData) -> float | None:
    """Median odometry step [s] of a bag (None with fewer than two samples)."""
    steps = np.diff(run.odom_t)
    steps = steps[steps > 0]
    return float(np.median(steps)) if len(steps) else None


def _with_bag_period(prm: ControllerParams, period: float, bag: str) -> ControllerParams:
    """Return ``prm`` at the control period of a bag (BadBagError when it is not one)."""
    try:
        return prm.with_(dt=period)
    except ValueError as exc:  # ControllerParams refuses the median odometry step
        msg = (f'bag {bag!r}: its odometry step {period:g} s is no control period ({exc}); '
               'give --dt')
        raise BadBagError(msg) from None


def _labels(bags: Sequence[str], labels: Sequence[str] | None) -> list[str]:
    if labels:
        if len(labels) != len(bags):
            msg = f'--labels: {len(labels)} labels for {len(bags)} bags'
            raise BadInputError(msg)
        return list(labels)
    names = [Path(b).name or str(b) for b in bags]
    if len(set(names)) < len(names):
        names = [str(b) for b in bags]
    return names


def analyze_bags(bags: Sequence[str], odom: str = 'odom', reference: str = 'reference',
                 command: str | None = None, state: str | None = 'controller_state',
                 params: ControllerParams | None = None,
                 progress: bool | None = None, salvage: bool = False,
                 auto_dt: bool = True, duration: float | None = None) -> list[BagResult]:
    """
    Read and measure each bag; one :class:`BagResult` per bag.

    ``auto_dt``: when s and u are recomputed, the control period (which
    scales the velocity limits) is the bag's median odometry step.
    ``duration``: only the first ``duration`` [s] after the run start
    (:func:`bagio.trim_run`).

    Keys: ``bag``, ``metrics``, ``run`` (:class:`bagio.RunData`), ``series``
    (:func:`bagio.as_sim_run`), ``source`` of s and u, ``samples``.
    """
    out: list[BagResult] = []
    for bag in bags:
        run = bagio.read_run(bag, odom=odom, reference=reference, command=command, state=state,
                             progress=progress, allow_salvage=salvage)
        if duration is not None:
            run = bagio.trim_run(run, duration)
        prm = params or ControllerParams()
        period = bag_period(run)
        if auto_dt and not run.has_state and period is not None:
            prm = _with_bag_period(prm, period, str(bag))
        series = bagio.as_sim_run(run, prm)
        m = metrics_of_run(series, prm)
        out.append({'bag': str(bag), 'run': run, 'series': series, 'metrics': m,
                    'source': series.source, 'samples': series.steps})
    return out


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
        lines.append(f'{k:<{width}}  {vals}  {_UNITS.get(k, "")}'.rstrip())
    return '\n'.join(lines)


def _describe(res: BagResult, label: str) -> str:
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
    lines += [f'- {_describe(r, lab)}' for r, lab in zip(results, labels)]
    return '\n'.join(lines) + '\n'


def _write(path: str, text: str, opt: str) -> None:
    p = Path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    except OSError as exc:
        msg = f'{opt}: cannot write {str(p)!r}: {exc.strerror}'
        raise BadInputError(msg) from None


def plot_bags(out_dir: str, results: Sequence[BagResult],
              labels: Sequence[str]) -> list[Path]:
    """Write xy, errors, surfaces and controls PNGs of the bags (overlaid) into ``out_dir``."""
    from smc_tracker.tools import plotting
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        msg = f'--plot: cannot create {str(out)!r}: {exc.strerror}'
        raise BadInputError(msg) from None
    runs = [r['series'] for r in results]
    labs = list(labels)
    torques = all(r.has_signal('tau_r') and r.has_signal('tau_l') for r in runs)
    try:
        return [plotting.plot_xy(out / 'xy.png', runs, labs),
                plotting.plot_errors(out / 'errors.png', runs, labs),
                plotting.plot_surfaces(out / 'surfaces.png', runs, labs),
                plotting.plot_controls(out / 'controls.png', runs, labs, torques=torques)]
    except OSError as exc:
        msg = f'--plot: cannot write into {str(out)!r}: {exc.strerror}'
        raise BadInputError(msg) from None


FEEDBACK_FIELDS = ('cross_track', 'along_track', 'heading_error', 'remaining_distance',
                   'remaining_time')


def feedback_summary(run: bagio.RunData) -> dict[str, float] | None:
    """
    Tracking feedback of the controller_state rows that tracked (status 0), or None.

    Keys: ``cross_track_rms_m``, ``cross_track_max_m``, ``along_track_max_m``
    (largest magnitudes), ``heading_error_max_rad``, ``goal_reached_s`` (the
    first row with goal_reached, NaN if none), ``rows``. None when the bag's
    controller_state has no feedback fields (recorded before they existed).
    """
    if not run.has_state or not all(f in run.state_fields for f in FEEDBACK_FIELDS):
        return None
    track = run.state_field('status') == 0.0
    if not track.any():
        return None
    cross = run.state_field('cross_track')[track]
    goal = (run.state_field('goal_reached')[track] > 0.5 if 'goal_reached' in run.state_fields
            else np.zeros(int(track.sum()), dtype=bool))
    t = run.state_field('t')[track]
    return {'cross_track_rms_m': float(np.sqrt(np.mean(cross ** 2))),
            'cross_track_max_m': float(np.max(np.abs(cross))),
            'along_track_max_m': float(np.max(np.abs(run.state_field('along_track')[track]))),
            'heading_error_max_rad': float(np.max(np.abs(
                run.state_field('heading_error')[track]))),
            'goal_reached_s': float(t[np.argmax(goal)] - run.t0) if goal.any() else math.nan,
            'rows': float(track.sum())}


def format_feedback(fb: dict[str, float], label: str) -> str:
    """One line of :func:`feedback_summary` for the bag ``label``."""
    goal = ('not reached' if math.isnan(fb['goal_reached_s'])
            else f'reached at {fb["goal_reached_s"]:.3f} s')
    return (f'{label}: tracking feedback (controller_state, {int(fb["rows"])} rows): '
            f'cross-track RMS {fb["cross_track_rms_m"]:.4g} m, max {fb["cross_track_max_m"]:.4g}'
            f' m; along-track max {fb["along_track_max_m"]:.4g} m; heading error max '
            f'{fb["heading_error_max_rad"]:.4g} rad; goal {goal}')


def main(args: argparse.Namespace) -> int:
    """Run ``smc-tracker analyze``; returns the exit code."""
    labels = _labels(args.bags, args.labels)
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        msg = f'--duration must be a finite number > 0 [s], got {args.duration!r}'
        raise BadInputError(msg)
    state = None if str(args.state).lower() == 'none' else args.state
    results = analyze_bags(args.bags, odom=args.odom, reference=args.reference,
                           command=args.command, state=state, params=controller_params(args),
                           progress=True if args.progress else None,
                           salvage=args.salvage,
                           auto_dt=not (args.config or args.dt is not None),
                           duration=args.duration)
    for res, lab in zip(results, labels):
        print(_describe(res, lab))
    print()
    print(format_side_by_side(results, labels))
    for res, lab in zip(results, labels):
        fb = feedback_summary(res['run'])
        if fb is not None:
            print(format_feedback(fb, lab))
    if args.json:
        if len(results) == 1:
            data: Any = json_metrics(results[0]['metrics'])
        else:
            data = {lab: json_metrics(r['metrics']) for r, lab in zip(results, labels)}
        _write(args.json, json.dumps(data, indent=2, allow_nan=False) + '\n', '--json')
    if args.report:
        _write(args.report, paper_report(results, labels), '--report')
        print(f'report: {args.report}')
    if args.plot:
        paths = plot_bags(args.plot, results, labels)
        print('figures: ' + ', '.join(str(p) for p in paths))
    return 0
