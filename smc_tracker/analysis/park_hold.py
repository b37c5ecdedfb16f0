"""
A parked robot stays parked: the hold after the end of a track, over many seeds.

For each track (``circle``, ``condition2``, ``arrive``, ``parking`` and the
waypoint track ``bay``: 3 m forward, a halt, back along a quarter circle of
radius 1.5 m into a bay with the ``theta`` column facing against the
motion, at rest from 10 s) and each disturbance seed the robot starts on the
reference and runs to 13 s after the end of the track. Measured (one numpy
batch a track, :func:`~smc_tracker.core.simulate.simulate`):

- the largest distance [m] and heading error [rad] from the end pose over
  [t_end + 3, t_end + 13] s (the 10 s hold);
- the largest heading error from the rest heading once the robot has been
  inside the hold band (``hold_radius`` and ``hold_heading`` of the
  controller) after the end.

``python -m smc_tracker.analysis.park_hold`` prints the table for 100 seeds;
``bench/bench_park_hold.py`` writes it to ``bench/results/park_hold.json``.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
import sys
from typing import Sequence

import numpy as np

from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.model import RobotParams
from smc_tracker.core.references import (arrive, Circle, condition2, load_waypoints_csv,
                                         parking, Trajectory)
from smc_tracker.core.simulate import RunSpec, simulate
from smc_tracker.errors import BadInputError

__all__ = ['BAY_ROWS', 'bay_csv', 'bay_track', 'TRACKS', 'track', 'HoldResult', 'hold_check',
           'DISTRIBUTIONS', 'POS_TOL', 'HEAD_TOL', 'SWING_TOL', 'main']

POS_TOL = 0.005     # [m] distance from the end pose during the hold
HEAD_TOL = 0.02     # [rad] heading error during the hold
SWING_TOL = 0.05    # [rad] heading from the rest heading once inside the hold band
HOLD_FROM = 3.0     # [s] after the end of the track
HOLD_FOR = 10.0     # [s]


def _bay_rows() -> tuple[tuple[float, float, float, float], ...]:
    """Rows (t [s], x [m], y [m], theta [rad]) of the reverse-into-a-bay track."""
    rows = [(0.0, 0.0, 0.0, 0.0), (2.0, 1.5, 0.0, 0.0), (4.0, 3.0, 0.0, 0.0),
            (5.0, 3.0, 0.0, 0.0)]                       # forward 3 m, halt 4..5 s
    radius = 1.5
    for i in range(1, 6):                               # back a quarter circle, 5..10 s
        ph = 0.5 * math.pi * i / 5.0
        # the robot faces -ph while its motion points along pi - ph (backwards)
        rows.append((5.0 + i, 3.0 - radius * math.sin(ph), radius - radius * math.cos(ph), -ph))
    return tuple(rows)


BAY_ROWS = _bay_rows()


def bay_csv() -> str:
    """Return the waypoint CSV text (t,x,y,theta) of the bay track."""
    lines = ['t,x,y,theta'] + [','.join(repr(round(c, 12)) for c in r) for r in BAY_ROWS]
    return '\n'.join(lines) + '\n'


def bay_track(folder: str | Path | None = None) -> Trajectory:
    """Return the bay track, read from its CSV (written to ``folder`` or a temporary one)."""
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(folder if folder is not None else tmp) / 'bay.csv'
        path.write_text(bay_csv())
        return load_waypoints_csv(path)


DISTRIBUTIONS = ('gaussian', 'truncated')
TRACKS = ('circle', 'condition2', 'arrive', 'parking', 'bay')


def track(name: str) -> Trajectory:
    """Return one of :data:`TRACKS` (defaults of the built-ins)."""
    if name == 'circle':
        return Circle()
    if name == 'condition2':
        return condition2()
    if name == 'arrive':
        return arrive()
    if name == 'parking':
        return parking()
    if name == 'bay':
        return bay_track()
    msg = f'track must be one of {", ".join(TRACKS)}, got {name!r}'
    raise BadInputError(msg)


@dataclass(frozen=True)
class HoldResult:
    """Per-seed results of one track, one control period, one distribution."""

    track: str
    dt: float                    # [s]
    distributions: tuple[str, ...]   # of each run
    seeds: tuple[int, ...]           # of each run
    pos_max: np.ndarray          # [m] over the hold
    head_max: np.ndarray         # [rad] over the hold
    swing_max: np.ndarray        # [rad] heading from the rest heading once inside the band
    diverged: np.ndarray         # bool

    @property
    def passed(self) -> np.ndarray:
        """Which seeds meet all three bounds (and stay finite)."""
        return ((self.pos_max <= POS_TOL) & (self.head_max <= HEAD_TOL)
                & (self.swing_max <= SWING_TOL) & ~self.diverged)


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.remainder(a + np.pi, 2.0 * np.pi) - np.pi


def hold_check(name: str, dt: float, distributions: Sequence[str], seeds: Sequence[int],
               params: ControllerParams | None = None,
               plant: RobotParams | None = None, backend: str = 'numpy') -> HoldResult:
    """
    Run ``name`` for every distribution and seed (one batch); measure the hold (module text).

    ``plant``: the simulated robot when it differs from the controller's model;
    ``backend``: :func:`~smc_tracker.core.simulate.simulate`'s (the same values).
    """
    traj = track(name)
    prm = (params or ControllerParams()).with_(dt=dt)
    r0 = traj.sample(0.0)
    pairs = [(d, int(s)) for d in distributions for s in seeds]
    runs = [RunSpec(prm, (r0.x, r0.y, r0.theta),
                    disturbance=DisturbanceParams(seed=s, distribution=d), plant=plant)
            for d, s in pairs]
    t_end = traj.duration
    with np.errstate(divide='ignore', invalid='ignore'):
        res = simulate(traj, runs, t_end + HOLD_FROM + HOLD_FOR + dt, signals=('mode',),
                       backend=backend)
    fin = traj.sample(t_end + 1e3)
    st, t = res.state, res.t
    pos = np.hypot(st[:, :, 0] - fin.x, st[:, :, 1] - fin.y)
    head = np.abs(_wrap(st[:, :, 2] - fin.theta))
    win = (t >= t_end + HOLD_FROM - 1e-9) & (t <= t_end + HOLD_FROM + HOLD_FOR + 1e-9)
    after = t >= t_end - 1e-9
    band = after & (pos <= prm.hold_radius) & (head <= prm.hold_heading)
    swing = np.full(len(runs), np.inf)
    for i in range(len(runs)):
        k = np.nonzero(band[i])[0]
        if len(k):
            swing[i] = float(np.nanmax(head[i, k[0]:]))
    with np.errstate(invalid='ignore'):
        return HoldResult(name, dt, tuple(d for d, _ in pairs), tuple(s for _, s in pairs),
                          np.nanmax(np.where(np.isfinite(pos[:, win]), pos[:, win], np.inf), 1),
                          np.nanmax(np.where(np.isfinite(head[:, win]), head[:, win], np.inf), 1),
                          swing, np.isfinite(res.diverged_at))


def main(argv: Sequence[str] | None = None) -> int:
    """Print the hold table for the seeds 0..N-1 (N = the first argument, default 100)."""
    args = list(sys.argv[1:] if argv is None else argv)
    n = int(args[0]) if args else 100
    for name in TRACKS:
        for dt in (0.001, 0.01):
            r = hold_check(name, dt, DISTRIBUTIONS, range(n))
            for dist in DISTRIBUTIONS:
                sel = np.asarray(r.distributions) == dist
                print(f'{name:10s} dt={dt:g} {dist:9s} passed {int(r.passed[sel].sum())}/{n}  '
                      f'pos max {r.pos_max[sel].max():.3g} m  '
                      f'head max {r.head_max[sel].max():.3g} rad  '
                      f'swing max {r.swing_max[sel].max():.3g} rad', flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
