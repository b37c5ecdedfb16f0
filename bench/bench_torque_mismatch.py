"""
Torque mode on a robot the controller did not model: mass, inertia and joint friction off.

Offline (``simulate`` with ``RunSpec.plant``): the 1 m/s circle (radius 2 m,
20 s) from its start pose, the shipped default limits, no random
disturbance; the plant's mass and yaw inertia above the controller's nominal
model (wheel and rotor inertia are part of the effective mass and inertia
of the reduced model) and viscous and Coulomb friction on each wheel joint.
Per controller (``smc``, ``kanayama``), the RMS position error against the
reference over the second half, for:

- ``nominal``: the nominal model (10 kg, 0.3 kg m^2, no friction), observer off;
- ``identified``: mass and inertia 3 % below the plant's (within identify's 5 %)
  and the plant's friction compensated, observer off;
- ``nominal+observer`` and ``identified+observer``: the same with the disturbance
  observer (``observer_bandwidth``).

Run: ``python bench/bench_torque_mismatch.py [--dt 0.01] [--bandwidth 20]
[--delay 0]``; writes ``bench/results/torque_mismatch.json``.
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
else:  # pragma: no cover - imported as bench.bench_torque_mismatch
    from bench import common

import numpy as np  # noqa: E402

from smc_tracker.core.controllers import ControllerParams  # noqa: E402
from smc_tracker.core.disturbance import DisturbanceParams  # noqa: E402
from smc_tracker.core.model import RobotParams  # noqa: E402
from smc_tracker.core.references import Circle  # noqa: E402
from smc_tracker.core.simulate import RunSpec, simulate  # noqa: E402

NAME = 'torque_mismatch'
PLANTS = {   # the simulated robots: (mass [kg], inertia [kg m^2]) against 10 kg, 0.3 kg m^2
    'mass +15 %, inertia +20 %': (11.5, 0.36),
    'mass +20 %, inertia +10 %': (12.0, 0.33),
    'mass -10 %, inertia -15 %': (9.0, 0.255),
}
FRICTION = {'friction_viscous': 0.005, 'friction_coulomb': 0.02}   # [N m s/rad], [N m]


def _rms_second_half(st: np.ndarray, ref: np.ndarray, t: np.ndarray) -> float:
    half = t >= 0.5 * t[-1]
    err = np.hypot(st[half, 0] - ref[half, 1], st[half, 1] - ref[half, 2])
    return float(np.sqrt(np.mean(err * err)))


def run(dt: float, bandwidth: float, delay: int) -> dict[str, Any]:
    """Simulate every plant, controller and variant; return the results dict."""
    circle = Circle(radius=2.0, speed=1.0, duration=20.0)
    r0 = circle.sample(0.0)
    off = DisturbanceParams(enabled=False)
    nominal = RobotParams()
    rows = []
    t0 = time.perf_counter()
    for plant_name, (m, inertia) in PLANTS.items():
        plant = RobotParams(mass=m, inertia=inertia, **FRICTION)
        ident = RobotParams(mass=0.97 * m, inertia=0.97 * inertia, **FRICTION)
        specs, keys = [], []
        for ctrl in ('smc', 'kanayama'):
            for variant, model, gain in (('nominal', nominal, 0.0),
                                         ('identified', ident, 0.0),
                                         ('nominal+observer', nominal, bandwidth),
                                         ('identified+observer', ident, bandwidth)):
                prm = ControllerParams(controller=ctrl, robot=model, observer_bandwidth=gain,
                                       dt=dt)
                specs.append(RunSpec(prm, (r0.x, r0.y, r0.theta), disturbance=off,
                                     delay_steps=delay, plant=plant))
                keys.append((ctrl, variant))
        with np.errstate(all='ignore'):
            res = simulate(circle, specs, circle.duration, signals=('saturation',))
        for i, (ctrl, variant) in enumerate(keys):
            rows.append({'plant': plant_name, 'controller': ctrl, 'variant': variant,
                         'rms_second_half_m': _rms_second_half(res.state[i], res.ref, res.t),
                         'saturated_steps': int(np.count_nonzero(res.signals['saturation'][i])),
                         'finite': bool(np.isnan(res.diverged_at[i]))})
            print(f'{plant_name:26s} {ctrl:9s} {variant:20s} '
                  f'{rows[-1]["rms_second_half_m"] * 1e3:9.4f} mm', flush=True)
    return {'name': NAME, 'dt_s': dt, 'observer_bandwidth_per_s': bandwidth,
            'delay_steps': delay, 'trajectory': 'circle r 2 m, 1 m/s, 20 s',
            'limits': 'shipped defaults', 'friction': FRICTION,
            'nominal_model': {'mass': nominal.mass, 'inertia': nominal.inertia},
            'rows': rows, 'elapsed_s': round(time.perf_counter() - t0, 1)}


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``--dt``, ``--bandwidth``, ``--delay``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument('--dt', type=float, default=0.01)
    ap.add_argument('--bandwidth', type=float, default=20.0)
    ap.add_argument('--delay', type=int, default=0)
    args = ap.parse_args(argv)
    data = run(args.dt, args.bandwidth, args.delay)
    suffix = '' if (args.dt, args.delay) == (0.01, 0) else f'_dt{args.dt:g}_delay{args.delay}'
    print(common.write_json(NAME + suffix, data))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
