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
from typing import Any, Sequence

from smc_tracker.analysis.bags import analyze_bags, BagResult
from smc_tracker.analysis.feedback import feedback_summary, format_feedback
from smc_tracker.analysis.metrics_text import json_metrics
from smc_tracker.analysis.report import describe_bag, format_side_by_side, paper_report
from smc_tracker.cli import options
from smc_tracker.core.controllers import ControllerParams
from smc_tracker.errors import BadInputError
from smc_tracker.params import inputs

__all__ = ['add_arguments', 'main', 'controller_params', 'plot_bags']

# the option groups of smc_tracker.cli.options this command has
SHARED = ('controller', 'topics')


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


def controller_params(args: argparse.Namespace) -> ControllerParams:
    """Build the ControllerParams of ``--config``, then ``--controller`` / ``--law`` over it."""
    prm = ControllerParams()
    if getattr(args, 'config', None):
        prm = inputs.load_config(args.config).controller
    return options.controller_overrides(prm, args)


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
    from smc_tracker.analysis import plotting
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
        print(describe_bag(res, lab))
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
