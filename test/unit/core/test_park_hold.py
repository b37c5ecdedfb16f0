"""
A parked robot stays parked (docs/design.md section 4.4).

After the end of circle, condition2, arrive, parking and a reverse-into-a-bay
waypoint track, from 3 s after the end and for 10 s: within 5 mm and 0.02 rad
of the end pose, and the heading never more than 0.05 rad from the rest
heading once inside the hold band. Offline, numpy batches, Gaussian and
truncated disturbance, 1 ms and 10 ms control periods. The tests run a sample
of seeds: more on the bay track (where the polar parking law, steering by the
bearing of a point a fraction of a millimetre away, swung the heading by up
to pi, the one track run at 1 ms here), two of each distribution on every
other track at 10 ms (the batch's cost is its number of steps). The 100 seeds of
every track and period are a measurement: ``bench/bench_park_hold.py``,
``bench/results/park_hold.json``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from smc_tracker.analysis.park_hold import (BAY_ROWS, bay_track, DISTRIBUTIONS, hold_check,
                                            HoldResult, TRACKS)
from smc_tracker.core.controllers import control, ControllerParams, Memory
from smc_tracker.core.ops import SCALAR
from smc_tracker.core.references import Reference
from smc_tracker.core.rest import MODE_ALIGN, MODE_HELD, MODE_PARK


def test_bay_track_is_the_described_manoeuvre() -> None:
    traj = bay_track()
    assert [(a, b, rev) for a, b, rev in traj.motions] == [(0.0, 4.0, False), (5.0, 10.0, True)]
    end = traj.sample(12.0)
    assert (end.x, end.y) == pytest.approx((1.5, 1.5), abs=1e-12)
    assert end.theta == pytest.approx(-math.pi / 2, abs=1e-12)
    assert (end.v, end.w, end.a, end.alpha) == (0.0, 0.0, 0.0, 0.0)
    mid = traj.sample(7.5)
    assert mid.v < 0.0                     # driven backwards
    assert math.hypot(mid.x - 3.0, mid.y - 1.5) == pytest.approx(1.5, abs=0.02)
    assert len(BAY_ROWS) == 9


def test_on_the_spot_the_heading_is_turned_by_the_hold_law() -> None:
    """
    At 0.07 mm from the rest pose, the heading 0.094 rad off: the hold law's turn command.

    w_c = hold_k_theta theta_e; from rest the commanded wdot is the velocity
    loop on s_w = w_c (kw s_w + l2 sat(s_w / B), minus the feed-forward 0):
    a turn towards the rest heading, whatever the bearing of the point.
    """
    prm = ControllerParams()
    ref = Reference(0.0, 1.5, 1.5, -math.pi / 2, 0.0, 0.0, 0.0, 0.0)
    for bearing in np.linspace(-math.pi, math.pi, 13):
        robot = (1.5 - 7e-5 * math.cos(bearing), 1.5 - 7e-5 * math.sin(bearing),
                 -math.pi / 2 + 0.094, 0.0, 0.0)
        c = control(robot, ref, Memory(0.0, MODE_PARK, 1), prm, SCALAR)
        assert c.mode == MODE_ALIGN
        s_w = prm.hold_k_theta * -0.094
        b2 = 4.0 * prm.l2 * prm.dt
        want = prm.rest_kw * s_w + prm.l2 * max(-1.0, min(1.0, s_w / b2))
        assert c.wdot == pytest.approx(max(want, -prm.limits.wdot_max), rel=1e-9)
        assert c.wdot < 0.0     # towards the rest heading (theta_e < 0 means turn right)
    # within the heading band it is held (and stays held up to twice the band)
    robot = (1.5, 1.5, -math.pi / 2 + 0.005, 0.0, 0.0)
    assert control(robot, ref, Memory(0.0, MODE_PARK, 1), prm, SCALAR).mode == MODE_HELD
    robot = (1.5, 1.5, -math.pi / 2 + 0.015, 0.0, 0.0)
    assert control(robot, ref, Memory(0.0, MODE_HELD, 1), prm, SCALAR).mode == MODE_HELD
    assert control(robot, ref, Memory(0.0, MODE_ALIGN, 1), prm, SCALAR).mode == MODE_ALIGN


def _assert_all_pass(res: HoldResult) -> None:
    bad = [(d, s, float(p), float(h), float(w)) for d, s, p, h, w, ok in
           zip(res.distributions, res.seeds, res.pos_max, res.head_max, res.swing_max,
               res.passed) if not ok]
    assert not bad, (f'{res.track} dt={res.dt}: {len(bad)} of {len(res.seeds)} runs fail '
                     f'(distribution, seed, pos max, head max, swing max): {bad[:5]}')


# a few runs: the float backend, many: the numpy batch (the same values, test_simulate_backend;
# less CPU each way)
@pytest.mark.parametrize('dt, seeds, backend', [(0.001, range(3), 'scalar'),
                                                (0.01, range(10), 'numpy')])
def test_bay_hold_sample_of_seeds(dt: float, seeds: range, backend: str) -> None:
    _assert_all_pass(hold_check('bay', dt, DISTRIBUTIONS, seeds, backend=backend))


@pytest.mark.parametrize('name', [t for t in TRACKS if t != 'bay'])
def test_hold_sample_of_seeds_on_every_track(name: str) -> None:
    _assert_all_pass(hold_check(name, 0.01, DISTRIBUTIONS, range(2), backend='scalar'))
