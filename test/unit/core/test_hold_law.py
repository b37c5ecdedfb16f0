"""
The hold law (``core.rest.hold_law``, docs/design.md section 4) against a hand-written closed loop.

Inside the hold band the law commands v_c = k_x x_e, w_c = k_theta theta_e and
a velocity loop makes (v, w) follow them. Integrated here by hand (explicit
Euler on the unicycle with the commanded accelerations, the posture error (3)
from ``model.posture_error``), a robot at rest beside the held pose with a
heading error turns towards it: the heading error and the distance decrease
and end near zero. The first step's angular acceleration has the sign of the
heading error (computed by hand below).
"""

from __future__ import annotations

import math

import pytest
from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.model import posture_error
from smc_tracker.core.ops import SCALAR
from smc_tracker.core.rest import hold_law

DT = 0.001   # [s] integration step


def _hold_run(th0: float, x0: float, seconds: float) -> list[tuple[float, float, float]]:
    """Return (t [s], x_e [m], theta_e [rad]) of a robot held at the origin pose (heading 0)."""
    prm = ControllerParams().with_(dt=DT)
    x, y, th, v, w = x0, 0.0, th0, 0.0, 0.0
    out = []
    for k in range(int(round(seconds / DT))):
        e = posture_error(SCALAR, x, y, th, 0.0, 0.0, 0.0)
        out.append((k * DT, e[0], e[2]))
        vdot, wdot, _sv, _sw = hold_law(SCALAR, (x, y, th, v, w), e, prm)
        x, y, th = x + DT * v * math.cos(th), y + DT * v * math.sin(th), th + DT * w
        v, w = v + DT * vdot, w + DT * wdot
    return out


def test_first_hold_step_turns_towards_the_held_heading() -> None:
    prm = ControllerParams().with_(dt=DT)
    the = 0.05   # [rad] theta_e = theta_r - theta: the robot must turn left
    robot = (0.0, 0.0, -the, 0.0, 0.0)
    _vdot, wdot, _sv, s_w = hold_law(SCALAR, robot, (0.0, 0.0, the), prm)
    # at rest: w_c = k_theta theta_e, its rate -k_theta w = 0, s_w = w_c
    b2 = 4.0 * prm.l2 * DT
    by_hand = (prm.rest_kw * prm.hold_k_theta * the
               + prm.l2 * min(1.0, prm.hold_k_theta * the / b2))
    assert s_w == pytest.approx(prm.hold_k_theta * the, rel=1e-12)
    assert wdot == pytest.approx(by_hand, rel=1e-12) and wdot > 0.0


@pytest.mark.parametrize('th0', [0.2, -0.2])
def test_a_held_robot_turns_back_to_the_pose(th0: float) -> None:
    run = _hold_run(th0, 0.01, 3.0)
    the = [abs(r[2]) for r in run]
    dist = [abs(r[1]) for r in run]
    assert the[0] == pytest.approx(abs(th0))
    assert max(the[len(the) // 2:]) < 0.1 * abs(th0)   # the second half: within 10 %
    assert the[-1] < 1e-2 and dist[-1] < 1e-2
