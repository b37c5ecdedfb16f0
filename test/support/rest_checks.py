"""
Measurements of stopping, holding, halting and reversing (docs/design.md section 4).

``python test/support/rest_checks.py`` prints every number that section
quotes; ``test/unit/core/test_rest.py`` asserts the same quantities. All runs are
offline (core simulator; single runs on the float backend, the computation of
a node, 13x faster than a numpy batch of one; the grid as one numpy batch),
default limits, 1 ms control period, the Gaussian disturbance of the paper
(variance 0.5, held 10 ms) unless stated.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import sys
import time
from typing import Sequence

import numpy as np

from smc_tracker.core.controllers import ControllerParams, MODE_TRACK
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.references import (arrive, Circle, condition1, condition2, parking,
                                         Trajectory, Waypoints)
from smc_tracker.core.simulate import RunSpec, simulate

__all__ = ['EndResult', 'end_of_trajectory', 'end_state_grid', 'halt_track', 'halt_run',
           'reverse_run', 'main']

DT = 1e-3  # [s]


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.remainder(a + np.pi, 2.0 * np.pi) - np.pi


@dataclass(frozen=True)
class EndResult:
    """How a run ends after its reference stopped at t_end."""

    name: str
    controller: str
    pos_at_3s: float        # [m] distance to the final pose 3 s after the end
    head_at_3s: float       # [rad]
    pos_max_3_10: float     # [m] largest distance from 3 s to 10 s after the end
    head_max_3_10: float    # [rad]
    path_after: float       # [m] path length driven after the end
    overshoot: float        # [m] largest distance from the final pose after the end
    modes: tuple[int, ...]  # modes used


def end_of_trajectory(traj: Trajectory, name: str, controller: str = 'smc',
                      seed: int = 0) -> EndResult:
    """Run ``traj`` from its start pose to 10.5 s after its end; measure the stop."""
    r0 = traj.sample(0.0)
    prm = ControllerParams(controller=controller, dt=DT)
    spec = RunSpec(prm, initial_pose=(r0.x, r0.y, r0.theta),
                   disturbance=DisturbanceParams(seed=seed))
    t_end = traj.duration
    res = simulate(traj, [spec], t_end + 10.5, DT, backend='scalar')
    st, t = res.state[0], res.t
    fin = traj.sample(t_end + 1e3)
    pos = np.hypot(st[:, 0] - fin.x, st[:, 1] - fin.y)
    head = np.abs(_wrap(st[:, 2] - fin.theta))
    k3, k10 = int(np.searchsorted(t, t_end + 3.0)), int(np.searchsorted(t, t_end + 10.0))
    after = t >= t_end
    path = float(np.sum(np.hypot(np.diff(st[after, 0]), np.diff(st[after, 1]))))
    modes = tuple(int(m) for m in np.unique(res.signals['mode'][0]))
    return EndResult(name, controller, float(pos[k3]), float(head[k3]),
                     float(pos[k3:k10 + 1].max()), float(head[k3:k10 + 1].max()), path,
                     float(pos[after].max()), modes)


def end_state_grid(controller: str = 'smc', seconds: float = 5.0,
                   disturbance: bool = True) -> dict[str, float]:
    """
    Rest from 288 end states: the reference rests at the origin, heading 0.

    Robot offsets 0.05, 0.25, 0.5 m in 8 directions, heading errors 0, +-pi/2, pi
    and speeds 0, 3, 6 m/s (6 m/s = the default limit), forward along its own
    heading: 3 x 8 x 4 x 3 = 288 runs in one batch. Returns the worst final
    distance and heading error after ``seconds`` and how many rest within
    1 cm / 0.02 rad.
    """
    runs = []
    for r in (0.05, 0.25, 0.5):
        for k in range(8):
            ang = k * math.pi / 4.0
            for dth in (0.0, math.pi / 2, -math.pi / 2, math.pi):
                for v in (0.0, 3.0, 6.0):
                    runs.append(((r * math.cos(ang), r * math.sin(ang), dth), v))
    specs = [RunSpec(ControllerParams(controller=controller, dt=DT), initial_pose=p,
                     initial_velocity=(v, 0.0),
                     disturbance=DisturbanceParams(enabled=disturbance, seed=i))
             for i, (p, v) in enumerate(runs)]
    res = simulate(condition1((0.0, 0.0, 0.0), seconds + 1.0), specs, seconds, DT,
                   record=False)
    fin = res.state[:, 0, :]
    pos = np.hypot(fin[:, 0], fin[:, 1])
    head = np.abs(_wrap(fin[:, 2]))
    ok = (pos <= 0.01) & (head <= 0.02)
    worst = int(np.argmax(pos / 0.01 + head / 0.02))
    return {'runs': float(len(specs)), 'rested': float(ok.sum()),
            'worst_pos_m': float(pos.max()), 'worst_heading_rad': float(head.max()),
            'worst_start_x': runs[worst][0][0], 'worst_start_y': runs[worst][0][1],
            'worst_start_theta': runs[worst][0][2], 'worst_start_v': runs[worst][1]}


def halt_track() -> Waypoints:
    """
    Return a waypoint track with a 4 s halt (the position repeats at t = 6 and 10 s).

    The motion after the halt is the point reflection of the one before it
    through the halt point, run backwards in time: the path goes on smoothly
    through the halt (the departure heading equals the arrival heading).
    """
    t = (0.0, 2.0, 4.0, 6.0, 10.0, 12.0, 14.0, 16.0)
    x = (0.0, 1.0, 2.5, 3.5, 3.5, 4.5, 6.0, 7.0)
    y = (0.0, 0.2, 0.8, 1.0, 1.0, 1.2, 1.8, 2.0)
    return Waypoints(t, x, y)


def halt_run(offset: tuple[float, float, float] = (0.0, 0.0, 0.0), controller: str = 'smc',
             seed: int = 0) -> dict[str, float]:
    """Run the halt track (to 20 s) from its start pose plus ``offset`` [m, m, rad]."""
    traj = halt_track()
    r0 = traj.sample(0.0)
    spec = RunSpec(ControllerParams(controller=controller, dt=DT),
                   initial_pose=(r0.x + offset[0], r0.y + offset[1], r0.theta + offset[2]),
                   disturbance=DisturbanceParams(seed=seed))
    res = simulate(traj, [spec], 20.0, DT, backend='scalar')
    st, t, ref = res.state[0], res.t, res.ref
    err = np.hypot(st[:, 0] - ref[:, 1], st[:, 1] - ref[:, 2])
    halt = (t > 6.0) & (t < 10.0)
    second = t >= 10.0
    speeds = np.abs(ref[halt, 4])
    return {'halt_ref_speed_max': float(speeds.max()),
            'halt_ref_headings': float(len(np.unique(ref[halt, 3]))),
            'halt_err_max_m': float(err[halt].max()),
            'rms_second_half_m': float(np.sqrt(np.mean(err[second] ** 2))),
            'start_offset_m': float(math.hypot(offset[0], offset[1]))}


def reverse_run(controller: str = 'smc', seed: int = 0) -> dict[str, float]:
    """Run the built-in parking manoeuvre from its start pose to 2 s after its end."""
    traj = parking()
    r0 = traj.sample(0.0)
    spec = RunSpec(ControllerParams(controller=controller, dt=DT),
                   initial_pose=(r0.x, r0.y, r0.theta), disturbance=DisturbanceParams(seed=seed))
    res = simulate(traj, [spec], traj.duration + 2.0, DT, backend='scalar')
    st, ref = res.state[0], res.ref
    err = np.hypot(st[:, 0] - ref[:, 1], st[:, 1] - ref[:, 2])
    head = np.abs(_wrap(st[:, 2] - ref[:, 3]))
    dirs = res.signals['direction'][0]
    modes = res.signals['mode'][0]
    return {'rms_m': float(np.sqrt(np.mean(err ** 2))), 'final_m': float(err[-1]),
            'final_heading_rad': float(head[-1]), 'heading_max_rad': float(head.max()),
            'reversing_steps': float(np.sum((dirs < 0) & (modes == MODE_TRACK)))}


def main(argv: Sequence[str] | None = None) -> int:
    """Print every measurement of docs/design.md section 4."""
    del argv
    t0 = time.monotonic()
    print('| run | controller | pos +3 s [m] | heading +3 s [rad] | max pos +3..+10 s [m] | '
          'max heading [rad] | path after end [m] | overshoot [m] | path bound [m] |')
    print('|---|---|---|---|---|---|---|---|---|')
    for name, traj in (('condition2', condition2()), ('circle', Circle()),
                       ('arrive', arrive())):
        for ctrl in ('smc', 'kanayama'):
            r = end_of_trajectory(traj, name, ctrl)
            print(f'| {name} | {ctrl} | {r.pos_at_3s:.2e} | {r.head_at_3s:.2e} | '
                  f'{r.pos_max_3_10:.2e} | {r.head_max_3_10:.2e} | {r.path_after:.3f} | '
                  f'{r.overshoot:.3f} | {2 * r.overshoot + 0.05:.3f} |')
    for ctrl in ('smc', 'kanayama'):
        g = end_state_grid(ctrl)
        print(f'grid {ctrl}: ' + ', '.join(f'{k}={v:.4g}' for k, v in g.items()))
    for ctrl in ('smc', 'kanayama'):
        for off in ((0.0, 0.0, 0.0), (1.0, -1.0, 0.5)):
            h = halt_run(off, ctrl)
            print(f'halt {ctrl} offset {off}: ' + ', '.join(f'{k}={v:.4g}' for k, v in h.items()))
    for ctrl in ('smc', 'kanayama'):
        rv = reverse_run(ctrl)
        print(f'parking {ctrl}: ' + ', '.join(f'{k}={v:.4g}' for k, v in rv.items()))
    print(f'({time.monotonic() - t0:.0f} s)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
