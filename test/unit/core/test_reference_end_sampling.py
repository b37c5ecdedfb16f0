"""
A reference that stops at speed, sampled beyond its end (the trajectory message).

``Circle(duration=20)`` runs at 1 m/s to t = 20 s and rests there after. Sampled
every 0.05 s over 25 s, the interval after the end must carry the jump to rest
(a point just after the end), not a quintic from 1 m/s to rest over 0.05 s
with no displacement, which runs past the end pose, turns back with the
heading flipped by pi and asks tens of m/s^2.
"""

from __future__ import annotations

import math

from smc_tracker.core.references import Circle
from smc_tracker.core.trajectory import from_reference


def test_the_sampled_reference_rests_at_the_end_pose_after_the_end() -> None:
    ref = Circle(duration=20.0)
    sampled = from_reference(ref, 25.0, 0.05)
    end = ref.sample(20.0)
    assert end.v == 1.0            # it stops at speed
    for k in range(1, 501):        # every 10 ms after the end
        r = sampled.sample(20.0 + 0.01 * k)
        assert (r.v, r.w, r.a, r.alpha) == (0.0, 0.0, 0.0, 0.0), r
        assert math.hypot(r.x - end.x, r.y - end.y) <= 1e-9, r
        assert abs(math.remainder(r.theta - end.theta, 2.0 * math.pi)) <= 1e-9, r
    # before the end, the circle exactly
    for k in range(0, 2001, 7):
        t = 0.01 * k
        r, q = sampled.sample(t), ref.sample(t)
        assert math.hypot(r.x - q.x, r.y - q.y) <= 1e-9 and abs(r.v - q.v) <= 1e-9, (t, r, q)


def test_a_reference_sampled_to_its_own_end_has_no_extra_point() -> None:
    ref = Circle(duration=20.0)
    assert len(from_reference(ref, 20.0, 0.05).points) == 401
