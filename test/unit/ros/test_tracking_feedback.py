"""ros/tracking_feedback.py on hand-computed cases (no DDS)."""

from __future__ import annotations

import math

import pytest
from smc_tracker.ros.tracking_feedback import frame_errors, Remaining


def test_frame_errors_signs_and_rotation() -> None:
    # reference at the origin heading +y: a robot at (-1, 2) is 1 m left and 2 m ahead
    cross, along, heading = frame_errors(-1.0, 2.0, math.pi / 2 + 0.1, 0.0, 0.0, math.pi / 2)
    assert cross == pytest.approx(1.0) and along == pytest.approx(2.0)
    assert heading == pytest.approx(0.1)
    cross, along, heading = frame_errors(3.0, -0.5, -math.pi + 0.05, 1.0, 0.0, math.pi - 0.05)
    assert cross == pytest.approx(-math.sin(0.05) * 2.0 + math.cos(0.05) * 0.5)
    assert along == pytest.approx(-math.cos(0.05) * 2.0 - math.sin(0.05) * 0.5)
    assert heading == pytest.approx(0.1)      # wrapped across +-pi
    # the error's length is kept by the rotation
    c, a, _ = frame_errors(0.3, -0.4, 0.0, 0.0, 0.0, 1.234)
    assert math.hypot(c, a) == pytest.approx(0.5)


def test_remaining_along_the_chords() -> None:
    # an L: 3 m along x in 3 s, then 4 m along y in 4 s
    rem = Remaining([0.0, 3.0, 7.0], [0.0, 3.0, 3.0], [0.0, 0.0, 4.0])
    assert rem.at(-1.0, 0.0, 0.0) == (7.0, 8.0)
    assert rem.at(0.0, 0.0, 0.0) == (7.0, 7.0)
    assert rem.at(1.5, 1.5, 0.0) == (5.5, 5.5)
    assert rem.at(5.0, 3.0, 2.0) == (2.0, 2.0)
    assert rem.at(7.0, 3.0, 4.0) == (0.0, 0.0) and rem.at(9.0, 3.0, 4.0) == (0.0, 0.0)
    with pytest.raises(ValueError, match='times, xs, ys must have one equal length >= 1'):
        Remaining([0.0], [0.0, 1.0], [0.0])
