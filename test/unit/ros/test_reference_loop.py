"""
The reference publisher's logic without rclpy (ros/reference_loop.py), in milliseconds.

Hand-computed cases: the point at clock time t is the trajectory sampled at
t - start; the three start modes; after the duration the final pose at rest
and ``finished`` once; lockstep answers each odometry stamp with the
reference at k dt; a non-finite reference or a negative stamp is not handed
out; the path and the trajectory message's content and start stamp.
"""

from __future__ import annotations

import math

import pytest
from smc_tracker.core.references import Circle, condition2, Reference
from smc_tracker.params import defaults
from smc_tracker.ros.reference_loop import (build_trajectory, Emit, ReferenceScheduler,
                                            RefPoint, scheduler_from_flat, SchedulerConfig)

NS = 1_000_000_000
MS = 1_000_000


def _sched(**kw: object) -> ReferenceScheduler:
    cfg = SchedulerConfig(**kw)  # type: ignore[arg-type]
    return ReferenceScheduler(condition2(), cfg)


def test_from_flat_takes_the_node_defaults() -> None:
    f = defaults('reference_publisher')
    s = scheduler_from_flat(f)
    assert s.cfg == SchedulerConfig.from_flat(f)
    assert s.cfg.start_mode == 'odom' and not s.cfg.lockstep and s.cfg.dt == f['dt']
    assert s.duration == condition2().duration        # duration 0: the trajectory's own
    assert s.traj.sample(2.0) == build_trajectory(f).sample(2.0) == condition2().sample(2.0)
    assert scheduler_from_flat({**f, 'duration': 3.5}).duration == 3.5


def test_a_duration_that_is_not_positive_is_refused() -> None:
    class Endless:
        duration = 0.0

        def sample(self, t: float) -> Reference:
            return Reference(t, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    with pytest.raises(ValueError, match=r'duration must be > 0 \[s\]'):
        ReferenceScheduler(Endless(), SchedulerConfig())
    assert ReferenceScheduler(Endless(), SchedulerConfig(duration=1.0)).duration == 1.0
    with pytest.raises(ValueError, match='start_mode'):
        SchedulerConfig(start_mode='later')


def test_odom_start_then_the_point_at_t_is_the_trajectory_at_t_minus_the_start() -> None:
    s = _sched()
    assert s.tick(5 * NS) == Emit()                    # no odometry yet: nothing
    # starts the run: the point at the start, the trajectory (stamped with it), the path
    assert s.on_odometry(2 * NS) == Emit((RefPoint(2 * NS, 0, condition2().sample(0.0)),),
                                         trajectory=True, path=True)
    assert s.trajectory()[1] == 2 * NS
    assert s.t_start_ns == 2 * NS
    assert s.log == [('info', 'odometry seen: start at 2.000 s')]
    assert s.on_odometry(3 * NS) == Emit() and s.t_start_ns == 2 * NS   # once
    assert s.tick(NS) == Emit()                        # before the start
    now = 2 * NS + 3_250 * MS                          # 3.25 s into the run
    out = s.tick(now)
    assert out == Emit((RefPoint(now, 3_250 * MS, condition2().sample(3.25)),), False)
    assert not s.finished


def test_time_start_and_immediate_start() -> None:
    s = _sched(start_mode='time', start_time=10.0)
    assert s.t_start_ns == 10 * NS
    assert s.on_odometry(NS) == Emit() and s.t_start_ns == 10 * NS   # odometry does not start
    assert s.tick(9 * NS) == Emit()
    out = s.tick(11 * NS)
    assert out.points == (RefPoint(11 * NS, NS, condition2().sample(1.0)),)
    s = _sched(start_mode='immediate')
    out = s.tick(7 * NS)                               # the first tick is t = 0
    assert out.points == (RefPoint(7 * NS, 0, condition2().sample(0.0)),)
    assert s.tick(7 * NS + 10 * MS).points[0].ref == condition2().sample(0.01)


def test_after_the_duration_the_final_pose_at_rest_and_finished_once() -> None:
    s = _sched(start_mode='immediate', duration=2.0)
    s.tick(0)
    assert s.tick(1_990 * MS).finished is False
    end = s.tick(2 * NS)                               # t = duration: finished now
    r = condition2().sample(2.0)
    assert end == Emit((RefPoint(2 * NS, 2 * NS, r),), True) and s.finished
    assert s.log[-1] == ('info', 'reference finished at t = 2.000 s')
    later = s.tick(5 * NS)                             # still streamed, not finished again
    assert not later.finished
    assert later.points[0].ref == Reference(5.0, r.x, r.y, r.theta, 0.0, 0.0, 0.0, 0.0)
    assert r.v != 0.0                                  # so the rest is not trivial


def test_a_tick_without_readers_samples_nothing_and_ends_at_the_same_tick() -> None:
    with_points = _sched(start_mode='immediate', duration=2.0)
    without = _sched(start_mode='immediate', duration=2.0)
    for now in range(0, 3 * NS, 10 * MS):
        a, b = with_points.tick(now), without.tick(now, point=False)
        assert b.points == ()
        assert a.points, now
        assert a.finished == b.finished, now
    assert without.finished and without.log == with_points.log
    assert without.log == [('info', 'first tick: start at 0.000 s'),
                           ('info', 'reference finished at t = 2.000 s')]


def test_lockstep_answers_each_odometry_at_k_dt() -> None:
    s = _sched(lockstep=True, dt=0.01, duration=0.05)
    assert s.tick(NS) == Emit()                        # the timer streams nothing
    first = s.on_odometry(0)                           # the first odometry starts the run
    assert first.trajectory and first.path and first.points[0].ref == condition2().sample(0.0)
    # a stamp 3 ns off k dt is snapped to k dt (the offline simulation's sample times)
    out = s.on_odometry(30 * MS + 3)
    assert out == Emit((RefPoint(30 * MS + 3, 30 * MS + 3, condition2().sample(3 * 0.01)),),
                       False)
    assert out.points[0].ref.t == 3 * 0.01             # exactly k * dt
    assert s.on_odometry(40 * MS).points[0].ref == condition2().sample(4 * 0.01)
    assert s.on_odometry(50 * MS).finished             # k dt = duration
    assert not s.on_odometry(60 * MS).finished         # once
    assert s.on_odometry(60 * MS).points[0].ref.v == 0.0   # after the end: at rest


def test_a_non_finite_reference_or_a_negative_stamp_is_not_handed_out() -> None:
    class Broken:
        duration = 1.0

        def sample(self, t: float) -> Reference:
            return Reference(t, 0.0, math.nan if t > 0.5 else 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    s = ReferenceScheduler(Broken(), SchedulerConfig(start_mode='immediate'))
    assert len(s.tick(0).points) == 1
    assert s.tick(NS) == Emit() and not s.finished     # the end point is nan: not finished
    assert s.log[1:] == [('error', 'reference not published: reference[2] = nan is not '
                                   'finite: message not published')]
    s = ReferenceScheduler(condition2(), SchedulerConfig(lockstep=True))
    assert s.on_odometry(-10 * MS) == Emit()
    assert s.log[-1][0] == 'error' and 'stamp must be >= 0 ns' in s.log[-1][1]


def test_path_and_trajectory_content() -> None:
    traj = Circle(speed=2.0)
    s = ReferenceScheduler(traj, SchedulerConfig(duration=1.0, path_resolution=0.3,
                                                 trajectory_resolution=0.25))
    path = s.path()
    # every 0.3 s, the last one at the end (1.0 s, not 1.2 s)
    assert [p.t for p in path] == pytest.approx([0.0, 0.3, 0.6, 0.9, 1.0])
    assert path[2] == traj.sample(0.6)
    sampled, start = s.trajectory()
    assert start == 0                                  # on the controller's first step
    assert sampled.duration == pytest.approx(1.0)
    assert sampled.sample(0.5).x == pytest.approx(traj.sample(0.5).x, abs=1e-12)
    timed = ReferenceScheduler(traj, SchedulerConfig(duration=1.0, start_mode='time',
                                                     start_time=4.5))
    assert timed.trajectory()[1] == 4_500_000_000
