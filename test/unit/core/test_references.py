"""References: pose, velocity and acceleration consistent with the kinematics (2)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from smc_tracker.core.references import (
    Circle, condition1, condition2, FigureEight, load_waypoints_csv, Reference, Waypoints,
)

H = 1e-5  # [s] central-difference step


def _check_derivatives(traj: object, times: np.ndarray, tol: float = 2e-6) -> None:
    """Central differences of the pose, v_r and w_r equal (v cos th, v sin th, w), a, alpha."""
    for t in times:
        r: Reference = traj.sample(float(t))  # type: ignore[attr-defined]
        rp: Reference = traj.sample(float(t) + H)  # type: ignore[attr-defined]
        rm: Reference = traj.sample(float(t) - H)  # type: ignore[attr-defined]
        dth = math.remainder(rp.theta - rm.theta, 2 * math.pi)
        fd = np.array([rp.x - rm.x, rp.y - rm.y, dth, rp.v - rm.v, rp.w - rm.w]) / (2.0 * H)
        want = np.array([r.v * math.cos(r.theta), r.v * math.sin(r.theta), r.w, r.a, r.alpha])
        scale = 1.0 + np.abs(want)
        err = np.abs(fd - want) / scale
        assert np.all(err < tol), (t, fd, want)
        assert r.t == t


def _away_from(times: np.ndarray, knots: list[float], gap: float = 1e-3) -> np.ndarray:
    keep = np.ones(len(times), dtype=bool)
    for k in knots:
        keep &= np.abs(times - k) > gap
    return times[keep]


def test_condition1_is_at_rest() -> None:
    traj = condition1()
    for t in (0.0, 1.0, 9.999, 10.0, 50.0):
        r = traj.sample(t)
        assert (r.x, r.y, r.theta) == (5.0, 3.0, pytest.approx(math.pi / 4))
        assert (r.v, r.w, r.a, r.alpha) == (0.0, 0.0, 0.0, 0.0)
    _check_derivatives(traj, np.linspace(0.01, 9.9, 20))


def test_condition2_velocities_of_section4() -> None:
    traj = condition2()
    r0 = traj.sample(0.0)
    assert (r0.x, r0.y, r0.theta) == (5.0, 3.0, pytest.approx(math.pi / 4))
    # [0,3) 5, 0 ; [3,7.7) 1.5, -0.5 (default for the lost digit) ; [7.7,10) 3, 0 ;
    # [10,15) 1.5, 0.5 ; [15,17) 3, 0 ; at rest afterwards
    for t, v, w in ((1.0, 5.0, 0.0), (5.0, 1.5, -0.5), (9.0, 3.0, 0.0), (12.0, 1.5, 0.5),
                    (16.0, 3.0, 0.0), (17.5, 0.0, 0.0)):
        r = traj.sample(t)
        assert (r.v, r.w, r.a, r.alpha) == (v, w, 0.0, 0.0), t
    assert traj.sample(5.0).w == pytest.approx(-0.5)
    assert condition2(w2=-0.3).sample(5.0).w == -0.3
    # first segment by hand: straight at 45 deg, 5 m/s for 3 s
    r = traj.sample(3.0 - 1e-9)
    assert r.x == pytest.approx(5.0 + 15.0 * math.cos(math.pi / 4), abs=1e-6)
    assert r.y == pytest.approx(3.0 + 15.0 * math.sin(math.pi / 4), abs=1e-6)


def test_condition2_pose_continuous_at_steps() -> None:
    traj = condition2()
    for ts in (3.0, 7.7, 10.0, 15.0, 17.0):
        a, b = traj.sample(ts - 1e-9), traj.sample(ts + 1e-9)
        assert math.hypot(a.x - b.x, a.y - b.y) < 1e-7, ts
        assert abs(math.remainder(a.theta - b.theta, 2 * math.pi)) < 1e-7, ts


def test_condition2_derivatives_between_steps() -> None:
    times = _away_from(np.linspace(0.01, 16.99, 120), [3.0, 7.7, 10.0, 15.0])
    _check_derivatives(condition2(), times)


def test_circle_derivatives_and_geometry() -> None:
    c = Circle(radius=2.0, speed=1.0, center=(0.5, -1.0), phase=0.3, duration=31.0)
    _check_derivatives(c, np.linspace(0.0, 30.0, 60))
    for t in np.linspace(0.0, 30.0, 13):
        r = c.sample(float(t))
        assert math.hypot(r.x - 0.5, r.y + 1.0) == pytest.approx(2.0, abs=1e-12)
        assert (r.v, r.w) == (1.0, pytest.approx(0.5))
    # after its duration the circle rests at its final pose
    end, later = c.sample(31.0), c.sample(40.0)
    assert (later.x, later.y, later.theta) == (end.x, end.y, end.theta)
    assert (later.v, later.w, later.a, later.alpha) == (0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize('size, period', [(2.0, 20.0), (1.0, 7.0)])
def test_figure8_derivatives(size: float, period: float) -> None:
    f = FigureEight(size=size, period=period, duration=2 * period + 1.0)
    _check_derivatives(f, np.linspace(0.0, 2 * period, 97))
    r = f.sample(period / 4)
    # x = A sin(W t), y = (A / 2) sin(2 W t) at a quarter period
    assert (r.x, r.y) == (pytest.approx(size), pytest.approx(0.0, abs=1e-12))


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_waypoints_csv_derivatives(tmp_path: Path) -> None:
    csv = _write(tmp_path / 'w.csv',
                 't,x,y\n0,0,0\n1,1,0.2\n2.5,2,1.5\n3,2.2,2.5\n5,0,3\n')
    w = load_waypoints_csv(csv)
    knots = [0.0, 1.0, 2.5, 3.0, 5.0]
    times = _away_from(np.linspace(0.01, 4.99, 150), knots)
    _check_derivatives(w, times)
    # the spline passes through the waypoints
    for tk, xk, yk in zip(knots, (0, 1, 2, 2.2, 0), (0, 0.2, 1.5, 2.5, 3)):
        r = w.sample(tk + 1e-12 if tk == 0.0 else tk - 1e-12)
        assert (r.x, r.y) == (pytest.approx(xk, abs=1e-9), pytest.approx(yk, abs=1e-9))
    assert w.duration == 5.0


def test_waypoints_with_theta_column(tmp_path: Path) -> None:
    csv = _write(tmp_path / 'w.csv', 't,x,y,theta\n0,0,0,0.5\n2,1,1,0.6\n4,3,1,0.7\n')
    w = load_waypoints_csv(csv)
    assert w.sample(-1.0).theta == 0.5   # at rest before the start: the file's theta
    assert w.sample(10.0).theta == 0.7   # and after the end
    _check_derivatives(w, _away_from(np.linspace(0.01, 3.99, 50), [2.0]))


def test_waypoints_constructor_rejects_non_increasing_t() -> None:
    with pytest.raises(ValueError, match='increase'):
        Waypoints((0.0, 1.0, 1.0), (0.0, 1.0, 2.0), (0.0, 0.0, 0.0))


def test_waypoints_csv_missing_column(tmp_path: Path) -> None:
    csv = _write(tmp_path / 'w.csv', 't,x\n0,0\n1,1\n')
    with pytest.raises(ValueError, match=r"column 'y'"):
        load_waypoints_csv(csv)


def test_waypoints_csv_non_number(tmp_path: Path) -> None:
    # the bad cell is in file row 3 (header = row 1), column x
    csv = _write(tmp_path / 'w.csv', 't,x,y\n0,0,0\n1,abc,0\n2,2,0\n')
    with pytest.raises(ValueError, match=r"row 3 column 'x'.*'abc'"):
        load_waypoints_csv(csv)


def test_waypoints_csv_non_finite(tmp_path: Path) -> None:
    csv = _write(tmp_path / 'w.csv', 't,x,y\n0,0,0\n1,1,nan\n')
    with pytest.raises(ValueError, match=r"row 3 column 'y'"):
        load_waypoints_csv(csv)


def test_waypoints_csv_non_increasing_t_names_the_file_row(tmp_path: Path) -> None:
    # file row 4 (header = row 1, the numbering of the non-number error) repeats t = 1
    csv = _write(tmp_path / 'w.csv', 't,x,y\n0,0,0\n1,1,0\n1,2,0\n3,3,0\n')
    with pytest.raises(ValueError, match=r'increase') as exc:
        load_waypoints_csv(csv)
    assert 'row 4' in str(exc.value), str(exc.value)
