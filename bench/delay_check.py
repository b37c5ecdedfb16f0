"""
Gains against actuation delay: steady RMS position error at delays of 0, 1, 2, ... control periods.

For each parameter file given (a ``tuned.yaml`` of ``smc-tracker tune``, or
none for the package defaults), the run on a trajectory (default
``docs/figures_tuning/val_loop.csv``, 20 s, 100 Hz, disturbance seed 0) is
simulated by ``core.simulate`` with ``RunSpec.delay_steps`` = 0, 1, 2 (the
torques computed at step k act from step k + d) and its steady RMS position
error (``core.metrics``, the second half of the run) printed: how much delay
the gains tolerate. This is the table of docs/tuning.md ("the tuned YAML in
the nodes").

Run: ``python bench/delay_check.py [--delays 0 1 2] [--config default|FILE.yaml ...]``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if __package__ in (None, ''):
    sys.path.insert(0, str(ROOT))

from smc_tracker.core.controllers import ControllerParams  # noqa: E402
from smc_tracker.core.disturbance import DisturbanceParams  # noqa: E402
from smc_tracker.core.metrics import compute_metrics  # noqa: E402
from smc_tracker.core.references import load_waypoints_csv  # noqa: E402
from smc_tracker.core.simulate import RunSpec, simulate  # noqa: E402
from smc_tracker.params import load_config  # noqa: E402


def params_of(spec: str, dt: float) -> ControllerParams:
    """Return the package defaults (``default``) or a parameter file's controller, at ``dt``."""
    if spec == 'default':
        return ControllerParams(dt=dt)
    return load_config(spec).controller.with_(dt=dt)


def table(configs: list[str], delays: list[int], trajectory: str, duration: float, dt: float,
          seed: int) -> dict[str, Any]:
    """Steady RMS position error [m] of each config at each delay (one batch per config)."""
    traj = load_waypoints_csv(trajectory)
    r0 = traj.sample(0.0)
    shown = Path(trajectory).resolve()
    shown_text = str(shown.relative_to(ROOT)) if shown.is_relative_to(ROOT) else trajectory
    out: dict[str, Any] = {'trajectory': shown_text, 'duration_s': duration, 'dt_s': dt,
                           'seed': seed, 'delays': delays, 'steady_rms_position_error_m': {}}
    for cfg in configs:
        prm = params_of(cfg, dt)
        specs = [RunSpec(params=prm, initial_pose=(r0.x, r0.y, r0.theta),
                         disturbance=DisturbanceParams(seed=seed), delay_steps=d)
                 for d in delays]
        with np.errstate(all='ignore'):
            res = simulate(traj, specs, duration, dt)
        row = []
        for i in range(len(delays)):
            r = res.run(i)
            sig = r.signal
            m = compute_metrics(r.step_t, sig('xe'), sig('ye'), sig('the'), sig('s1'),
                                sig('s2'), sig('u1'), sig('u2'), r.diverged_at)
            row.append(m['steady_rms_position_error_m'])
        out['steady_rms_position_error_m'][cfg] = row
    return out


def main(argv: list[str] | None = None) -> int:
    """Command line."""
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--config', nargs='+', default=['default'],
                    help='parameter files (tuned.yaml), or default')
    ap.add_argument('--delays', nargs='+', type=int, default=[0, 1, 2])
    ap.add_argument('--trajectory', default=str(ROOT / 'docs' / 'figures_tuning' /
                                                'val_loop.csv'))
    ap.add_argument('--duration', type=float, default=20.0)
    ap.add_argument('--dt', type=float, default=0.01)
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--json', type=Path, default=None, help='also write the table here')
    a = ap.parse_args(argv)
    data = table(a.config, a.delays, a.trajectory, a.duration, a.dt, a.seed)
    print('| gains | ' + ' | '.join(f'delay {d}' for d in a.delays) + ' |')
    print('|---|' + '---|' * len(a.delays))
    for cfg, row in data['steady_rms_position_error_m'].items():
        cells = ' | '.join('diverged' if v is None else f'{1e3 * v:.3g} mm' for v in row)
        print(f'| {cfg} | {cells} |')
    if a.json:
        a.json.write_text(json.dumps(data, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
