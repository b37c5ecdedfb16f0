"""
Final and steady errors of the paper's Conditions 1 and 2 for one checkout of the package.

Usage: ``python docs/scripts/compare_conditions.py [PACKAGE_ROOT]`` (default: this
repository). Given the root of another version of the package (a ``git worktree`` of it),
it prints the same table for that version, e.g. one without the rest/hold logic of
docs/design.md section 4.

For each condition, law and limits (on/off) it prints four runs: no
disturbance, then seeds 0, 1, 2 of the Gaussian disturbance, each as
``final position error / final heading error / RMS position error over the
last 40 %`` [m / rad / m]. Controller ``smc`` with its defaults, 1 ms period.
"""

from __future__ import annotations

import os
import sys

import numpy as np


def main(root: str) -> int:
    """Print the table for the package found under ``root``."""
    sys.path.insert(0, os.path.abspath(root))
    from smc_tracker.core.controllers import ControllerParams
    from smc_tracker.core.disturbance import DisturbanceParams
    from smc_tracker.core.limits import LimitParams
    from smc_tracker.core.references import condition1, condition2
    from smc_tracker.core.simulate import RunSpec, simulate
    import smc_tracker
    print(f'package: {os.path.dirname(smc_tracker.__file__)}')
    for name, traj, dur in (('condition1', condition1(), 10.0),
                            ('condition2', condition2(), 17.0)):
        for law in ('sign', 'power', 'proposed'):
            for lim in ('on', 'off'):
                limits = LimitParams.experiment() if lim == 'on' else LimitParams.off()
                specs = [RunSpec(ControllerParams(law=law, limits=limits),
                                 disturbance=DisturbanceParams(enabled=s >= 0, seed=max(s, 0)))
                         for s in (-1, 0, 1, 2)]
                res = simulate(traj, specs, dur, 1e-3)
                cells = []
                for i in range(len(specs)):
                    st, ref = res.state[i], res.ref
                    e = np.hypot(st[:, 0] - ref[:, 1], st[:, 1] - ref[:, 2])
                    h = np.abs(np.remainder(st[:, 2] - ref[:, 3] + np.pi, 2 * np.pi) - np.pi)
                    k = int(len(e) * 0.6)
                    cells.append(f'{e[-1]:.2e}/{h[-1]:.2e}/{np.sqrt(np.mean(e[k:] ** 2)):.2e}')
                print(name, law, f'limits {lim}:', ' '.join(cells))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else
                  os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..')))
