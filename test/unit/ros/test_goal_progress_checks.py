"""ros/goal_checker.py and ros/progress_checker.py on hand-computed cases (no DDS)."""

from __future__ import annotations

import math

import pytest
from smc_tracker.ros.goal_checker import GoalChecker, GoalTolerances
from smc_tracker.ros.progress_checker import ProgressChecker


def test_goal_is_reached_once_and_only_after_the_end() -> None:
    g = GoalChecker(GoalTolerances())
    assert not g.update(False, 0.0, 0.0, 0.0, 0.0)        # at the pose, but not ended
    assert not g.xy_latched
    assert not g.update(True, 0.26, 0.0, 0.0, 0.0)        # 0.26 m > 0.25 m
    assert not g.update(True, 0.2, 0.3, 0.0, 0.0)         # heading 0.3 rad > 0.25
    assert g.xy_latched                                   # stateful: position latched
    assert not g.update(True, 0.4, 0.1, 0.3, 0.0)         # moving: 0.3 m/s > 0.25
    assert not g.update(True, 0.4, 0.1, 0.0, -0.3)        # turning: 0.3 rad/s > 0.25
    assert g.update(True, 0.4, 0.1, 0.1, 0.1)             # latched position, heading ok
    assert g.reached
    assert not g.update(True, 0.0, 0.0, 0.0, 0.0)         # once
    g.reset()
    assert not g.reached and not g.xy_latched
    assert g.update(True, 0.1, 2.0 * math.pi + 0.1, 0.0, 0.0)   # the heading wraps


def test_goal_not_stateful_checks_the_position_every_step() -> None:
    g = GoalChecker(GoalTolerances(stateful=False))
    assert not g.update(True, 0.2, 0.3, 0.0, 0.0)
    assert not g.xy_latched
    assert not g.update(True, 0.4, 0.1, 0.0, 0.0)
    assert g.update(True, 0.25, -0.25, -0.25, 0.25)       # the bounds themselves count


@pytest.mark.parametrize('name', ['xy_tolerance', 'yaw_tolerance', 'stopped_v', 'stopped_w'])
def test_goal_tolerances_refuse_bad_values(name: str) -> None:
    with pytest.raises(ValueError, match=f'goal {name} must be a finite number > 0, got 0.0'):
        GoalTolerances(**{name: 0.0})


def test_progress_fails_after_time_within_the_radius() -> None:
    p = ProgressChecker(radius=0.5, time=10.0)
    dt = 0.01
    # the reference moves on at 1 m/s, the robot stays
    ks = [k for k in range(1, 2000) if p.update(k * dt, 0.0, 0.0, k * dt, 0.0, True)]
    # baseline at t = 0.01 s; the first step more than 10 s later: k = 1002 (t = 10.02 s)
    assert ks[0] == 1002 and ks == list(range(1002, 2000))
    assert p.failed
    p.reset()
    assert not p.failed and p.baseline is None


def test_progress_moving_robot_never_fails() -> None:
    p = ProgressChecker(radius=0.5, time=10.0)
    # 0.06 m/s: leaves the 0.5 m circle every 8.4 s, within the 10 s
    assert not any(p.update(k * 0.1, 0.006 * k, 0.0, 0.1 * k, 0.0, True)
                   for k in range(2000))
    # 0.04 m/s: 12.5 s to leave it: fails once 10 s have passed
    p = ProgressChecker(radius=0.5, time=10.0)
    fails = [k for k in range(2000) if p.update(k * 0.1, 0.004 * k, 0.0, 0.1 * k, 0.0, True)]
    assert fails and abs(fails[0] * 0.1 - 10.1) < 1e-9


def test_progress_not_asked_of_a_resting_or_turning_reference() -> None:
    p = ProgressChecker(radius=0.5, time=10.0)
    # the reference rests (or turns on the spot) for 100 s before its end: no failure
    assert not any(p.update(k * 0.1, 0.0, 0.0, 1.0, 2.0, True) for k in range(1000))
    # it creeps 0.4 m in 20 s: within the radius, still none
    p = ProgressChecker(radius=0.5, time=10.0)
    assert not any(p.update(k * 0.1, 0.0, 0.0, 0.002 * k, 0.0, True) for k in range(200))
    # once it has moved more than the radius since the baseline, and 10 s have passed
    p = ProgressChecker(radius=0.5, time=10.0)
    fails = [k for k in range(400) if p.update(k * 0.1, 0.0, 0.0, 0.02 * k, 0.0, True)]
    assert fails and fails[0] == 101    # 0.2 m/s: past 0.5 m at 2.6 s, 10 s at 10.1 s
    p = ProgressChecker(radius=0.5, time=10.0)
    fails = [k for k in range(400) if p.update(k * 0.1, 0.0, 0.0, 0.004 * k, 0.0, True)]
    assert fails and fails[0] == 126   # 0.504 m > 0.5 m first at k = 126 (12.6 s > 10 s)


def test_progress_not_checked_outside_tracking_or_disabled() -> None:
    p = ProgressChecker(radius=0.5, time=1.0)
    assert not any(p.update(k * 0.1, 0.0, 0.0, k, 0.0, False) for k in range(100))  # ended
    assert p.baseline is None
    p = ProgressChecker(radius=0.5, time=0.0)
    assert not any(p.update(k * 0.1, 0.0, 0.0, k, 0.0, True) for k in range(100))
    with pytest.raises(ValueError, match='progress radius must be a finite number > 0 m'):
        ProgressChecker(radius=0.0)
    with pytest.raises(ValueError, match='progress time must be a finite number >= 0 s'):
        ProgressChecker(time=-1.0)
