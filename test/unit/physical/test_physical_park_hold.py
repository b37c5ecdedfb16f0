"""
A parked robot stays parked on the physical robot (MuJoCo, lockstep: simulated time).

The reverse-into-a-bay waypoint track (3 m forward, a halt, back along a
quarter circle into the bay, at rest from 10 s) with the shipped
configuration, in torque and in cmd_vel mode: from 3 s after the end and for
10 s within 5 mm and 0.02 rad of the end pose against the odometry, the
heading never more than 0.05 rad from the rest heading once inside the hold
band. In cmd_vel mode the held robot is pulled onto the end pose by the hold
law's velocities (within a fifth of the bound, where a zero command leaves it
where it entered the band).
"""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip('mujoco')

from smc_tracker.analysis.park_hold import HEAD_TOL, POS_TOL, SWING_TOL  # noqa: E402
from smc_tracker.params import load_config  # noqa: E402
from smc_tracker.physical.hold import physical_hold  # noqa: E402

ROOT = Path(__file__).resolve().parents[3]


@pytest.mark.parametrize('cmd_vel', [False, True], ids=['torque', 'cmd_vel'])
def test_bay_hold_on_the_physical_robot(cmd_vel: bool) -> None:
    prm = load_config(ROOT / 'config' / 'smc_tracker.yaml').controller
    h = physical_hold('bay', prm, cmd_vel)
    assert h.mode == ('cmd_vel' if cmd_vel else 'torque')
    assert h.pos_max <= 0.2 * POS_TOL, h
    assert h.head_max <= HEAD_TOL and h.swing_max <= SWING_TOL, h
    assert h.passed
    # the physics agrees: the wheels did not slip away from the odometry's pose
    assert h.true_pos_max <= 2.0 * POS_TOL, h
