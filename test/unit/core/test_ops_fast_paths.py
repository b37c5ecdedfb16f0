"""The numpy backend's short cuts give exactly what the general calls give."""

from __future__ import annotations

import math

import numpy as np

from smc_tracker.core.controllers import _mirror, _surfaces_approach, control, ControllerParams, \
    Memory
from smc_tracker.core.model import posture_error_cs
from smc_tracker.core.ops import all_true, any_true, NUMPY
from smc_tracker.core.references import Reference
from smc_tracker.core.rest import MODE_HELD, MODE_PARK, MODE_TRACK, park_angles, select_mode, \
    travel_direction


def test_clip_is_np_clip_bit_for_bit() -> None:
    """NaN, signed zeros, infinities and crossed bounds: the same bits as np.clip."""
    x = np.array([math.nan, -0.0, 0.0, math.inf, -math.inf, 1.5, -1.5, 0.3, -2.0, 2.0])
    for lo, hi in ((-1.0, 1.0), (0.0, 0.0), (-0.0, 0.0), (1.0, -1.0),
                   (np.linspace(-2, 0, x.size), np.linspace(0, 2, x.size)),
                   (np.full(x.size, -0.0), np.full(x.size, math.nan))):
        got, want = NUMPY.clip(x, lo, hi), np.clip(x, lo, hi)
        assert got.dtype == want.dtype and got.tobytes() == want.tobytes(), (lo, hi)


def test_any_and_all_of_one_value_are_np_any_and_np_all() -> None:
    for v in (True, False, 0, 1, 0.0, -0.0, 2.5, math.nan, np.bool_(True), np.bool_(False),
              np.float64(0.0), np.float64(math.nan), np.int64(0), np.int64(3)):
        assert any_true(NUMPY, v) is bool(np.any(v)), v
        assert all_true(NUMPY, v) is bool(np.all(v)), v
    for a in (np.array([False, True]), np.array([True, True]), np.zeros(0, dtype=bool)):
        assert any_true(NUMPY, a) is bool(np.any(a)) and all_true(NUMPY, a) is bool(np.all(a))


def test_select_mode_of_moving_references_is_tracking_in_their_direction() -> None:
    """What control uses while no reference rests: select_mode's own answer, exactly."""
    rng = np.random.default_rng(3)
    n = 64
    v = rng.choice([-1.0, 0.0, 1.0], n) * rng.uniform(0.1, 2.0, n)
    a = np.where(v == 0.0, rng.choice([-0.5, 0.5], n), rng.uniform(-1.0, 1.0, n))
    ref = Reference(0.0, rng.uniform(-3, 3, n), rng.uniform(-3, 3, n), rng.uniform(-3, 3, n),
                    v, rng.uniform(-1, 1, n), a, rng.uniform(-1, 1, n))
    robot = tuple(rng.uniform(-3, 3, n) for _ in range(5))
    mem = Memory(np.zeros(n), rng.choice([MODE_TRACK, MODE_PARK], n), rng.choice([-1, 1], n))
    prm = ControllerParams()
    e = posture_error_cs(NUMPY, robot[0], robot[1], robot[2], ref.x, ref.y, ref.theta)
    mode, dirn = select_mode(NUMPY, mem, e, park_angles(NUMPY, robot, ref), ref, prm)
    assert np.array_equal(mode, MODE_TRACK + 0 * mem.mode)
    assert np.array_equal(dirn, travel_direction(NUMPY, ref, mem.direction))
    assert set(np.unique(dirn)) == {-1, 1}


def test_with_no_run_tracking_the_aim_point_filter_is_the_tracking_law_s() -> None:
    """Every run parked or held: control skips the tracking law; its d_dot is still (16)'s."""
    rng = np.random.default_rng(5)
    n = 48
    ref = Reference(0.0, rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-3, 3, n),
                    np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n))
    robot = (ref.x + rng.uniform(-0.3, 0.3, n), ref.y + rng.uniform(-0.3, 0.3, n),
             rng.uniform(-3, 3, n), rng.uniform(-1, 1, n), rng.uniform(-1, 1, n))
    mem = Memory(rng.uniform(0.0, 0.5, n), rng.choice([MODE_PARK, MODE_HELD], n),
                 rng.choice([-1, 1], n))
    prm = ControllerParams()
    cmd = control(robot, ref, mem, prm, NUMPY)
    assert not np.any(cmd.mode == MODE_TRACK) and set(np.unique(cmd.direction)) == {-1, 1}
    e = posture_error_cs(NUMPY, robot[0], robot[1], robot[2], ref.x, ref.y, ref.theta)
    _, ref_w, e_w = _mirror(NUMPY, robot, ref, e, cmd.direction)
    want = _surfaces_approach(NUMPY, e_w, robot, ref_w, mem.d, prm)[7]
    assert want.tobytes() == np.asarray(cmd.d_dot).tobytes()
    assert np.all(cmd.r1 == 0.0) and np.all(cmd.det == 1.0)
