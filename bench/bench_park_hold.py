"""
A parked robot stays parked: the hold after the end of five tracks, 100 seeds.

For circle, condition2, arrive, parking and the reverse-into-a-bay waypoint
track (``smc_tracker.analysis.park_hold``), 1 ms and 10 ms control periods,
Gaussian and truncated disturbance, seeds 0..N-1 (default 100): how many runs
stay within 5 mm and 0.02 rad of the end pose from 3 s to 13 s after the end
and keep the heading within 0.05 rad of the rest heading once inside the hold
band, with the worst values. Offline, default controller parameters.

Run: ``python bench/bench_park_hold.py [--seeds N] [--controller smc]``;
writes ``bench/results/park_hold.json``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import time
from typing import Any, Sequence

if __package__ in (None, ''):
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import common  # type: ignore[import-not-found]
else:  # pragma: no cover - imported as bench.bench_park_hold
    from bench import common

import numpy as np  # noqa: E402

from smc_tracker.analysis.park_hold import (  # noqa: E402
    DISTRIBUTIONS, HEAD_TOL, hold_check, POS_TOL, SWING_TOL, TRACKS)
from smc_tracker.core.controllers import ControllerParams  # noqa: E402

NAME = 'park_hold'


def run(seeds: int, controller: str) -> dict[str, Any]:
    """Measure every track, period and distribution; return the results dict."""
    rows = []
    t0 = time.perf_counter()
    for name in TRACKS:
        for dt in (0.001, 0.01):
            r = hold_check(name, dt, DISTRIBUTIONS, range(seeds),
                           ControllerParams(controller=controller))
            for dist in DISTRIBUTIONS:
                sel = np.asarray(r.distributions) == dist
                rows.append({'track': name, 'dt_s': dt, 'distribution': dist,
                             'runs': int(sel.sum()), 'passed': int(r.passed[sel].sum()),
                             'failed_seeds': [s for s, ok, m in zip(r.seeds, r.passed, sel)
                                              if m and not ok],
                             'pos_max_m': float(r.pos_max[sel].max()),
                             'head_max_rad': float(r.head_max[sel].max()),
                             'swing_max_rad': float(r.swing_max[sel].max())})
                print(f'{name:10s} dt={dt:g} {dist:9s} {rows[-1]["passed"]}/{rows[-1]["runs"]}'
                      f'  pos {rows[-1]["pos_max_m"]:.3g} m  head {rows[-1]["head_max_rad"]:.3g}'
                      f' rad  swing {rows[-1]["swing_max_rad"]:.3g} rad', flush=True)
    return {'name': NAME, 'machine': common.machine_info(), 'controller': controller,
            'seeds': seeds, 'bounds': {'pos_m': POS_TOL, 'head_rad': HEAD_TOL,
                                       'swing_rad': SWING_TOL, 'hold_s': [3.0, 13.0]},
            'rows': rows, 'all_passed': all(r['passed'] == r['runs'] for r in rows),
            'elapsed_s': round(time.perf_counter() - t0, 1)}


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``--seeds N``, ``--controller``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument('--seeds', type=int, default=100)
    ap.add_argument('--controller', default='smc', choices=('smc', 'kanayama'))
    args = ap.parse_args(argv)
    data = run(args.seeds, args.controller)
    name = NAME if args.controller == 'smc' else f'{NAME}_{args.controller}'
    print(common.write_json(name, data))
    return 0 if data['all_passed'] else 1


if __name__ == '__main__':
    raise SystemExit(main())
