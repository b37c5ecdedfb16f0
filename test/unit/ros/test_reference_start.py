"""
One start for every form of the reference, without rclpy (reference_loop, controller_loop).

The reference publisher decides the start once and sends the trajectory
with that absolute start as its header stamp; the controller tracks it from
that instant (a start already past is sampled at the odometry stamp, not
re-based to the step that first sees it); a start stamp of 0 is resolved by
the controller; the start the controller announces is the one the stream,
the path and ``reference_finished`` follow, also when it changes. Hand-made
cases, and the two loops chained with a delivery latency between them.
"""

from __future__ import annotations

import math

import pytest
from smc_tracker.core.references import Circle, condition2, Reference
from smc_tracker.core.trajectory import from_reference, SampledTrajectory
from smc_tracker.params import controller_params_from, defaults
from smc_tracker.ros.controller_loop import ActiveTrajectory, ControllerLoop, LoopConfig
from smc_tracker.ros.reference_loop import Emit, ReferenceScheduler, SchedulerConfig

NS = 1_000_000_000
MS = 1_000_000


def _sched(traj: object = None, **kw: object) -> ReferenceScheduler:
    cfg = SchedulerConfig(**kw)  # type: ignore[arg-type]
    return ReferenceScheduler(traj or Circle(), cfg)  # type: ignore[arg-type]


def _loop(**kw: object) -> ControllerLoop:
    cfg = LoopConfig(**{'dt': 0.01, **kw})  # type: ignore[arg-type]
    return ControllerLoop(controller_params_from(defaults('smc_controller')).with_(dt=0.01), cfg)


def _dist(a: Reference, b: Reference) -> float:
    dth = math.remainder(a.theta - b.theta, 2.0 * math.pi)
    return max(math.hypot(a.x - b.x, a.y - b.y), abs(dth))


# the reference publisher ---------------------------------------------------------------------

@pytest.mark.parametrize('mode, first_event, start', [
    ('odom', 'odom', 2 * NS + 274 * MS),     # the first odometry's stamp
    ('immediate', 'tick', 3 * NS),           # the first tick's clock time
    ('time', 'begin', 4 * NS + 500 * MS),    # start_time
])
def test_the_trajectory_goes_out_once_the_start_is_decided_stamped_with_it(
        mode: str, first_event: str, start: int) -> None:
    s = _sched(start_mode=mode, start_time=4.5)
    began = s.begin()
    assert began.trajectory == (first_event == 'begin')
    if first_event == 'odom':
        assert s.tick(NS) == Emit()                          # nothing before the odometry
        out = s.on_odometry(start)
    elif first_event == 'tick':
        out = s.tick(start)
    else:
        out = began
    assert out.trajectory and out.path
    assert s.start_ns == s.t_start_ns == start
    sampled, stamp = s.trajectory()
    assert stamp == start                                     # the absolute start, not 0
    assert sampled.duration == pytest.approx(s.duration)
    # decided once: later events send nothing again
    assert not s.on_odometry(start + 3 * NS).trajectory
    later = s.tick(start + 1_230 * MS)
    assert not later.trajectory and later.points[0].from_start == 1_230 * MS
    assert _dist(later.points[0].ref, Circle().sample(1.23)) == 0.0


def test_the_stream_path_and_end_follow_the_announced_start() -> None:
    s = _sched(start_mode='odom', duration=5.0)
    s.on_odometry(10 * NS)
    ours = s.sampled()
    assert s.is_ours(ours)
    # the controller announces what it was sent: nothing changes
    assert s.on_announced(10 * NS, True, 10 * NS + 200 * MS) == Emit()
    assert s.log[-1] == ('info', 'odometry seen: start at 10.000 s')
    # it re-timed the trajectory 0.35 s later (a stall): stream and path follow
    moved = s.on_announced(10 * NS + 350 * MS, True, 12 * NS)
    assert moved == Emit(path=True) and s.start_ns == 10 * NS + 350 * MS
    assert s.t_start_ns == 10 * NS                            # the trajectory's own stamp
    p = s.tick(12 * NS).points[0]
    assert p.from_start == 1_650 * MS and _dist(p.ref, Circle().sample(1.65)) == 0.0
    assert not s.tick(15 * NS + 340 * MS).finished            # 4.99 s after the new start
    assert s.tick(15 * NS + 350 * MS).finished                # 5 s after it
    # a start moved past the end again: not finished any more, finished again 5 s after it
    back = s.on_announced(12 * NS, True, 15 * NS + 400 * MS)
    assert back == Emit(path=True, unfinished=True) and not s.finished
    assert not s.tick(16 * NS + 990 * MS).finished
    assert s.tick(17 * NS).finished
    # moved while already over: still over, reference_finished stays true
    assert s.on_announced(12 * NS + 10 * MS, True, 30 * NS) == Emit(path=True)
    assert s.finished


def test_announcements_of_another_trajectory_or_an_earlier_run_are_not_followed() -> None:
    s = _sched(start_mode='odom')
    # latched from an earlier run, before this run's start is decided: ignored
    assert s.on_announced(1 * NS, True, 5 * NS) == Emit() and s.start_ns is None
    s.on_odometry(5 * NS)
    assert s.on_announced(1 * NS, True, 5 * NS) == Emit() and s.start_ns == 5 * NS
    # another client's trajectory (a plan): ignored, said once per announcement
    assert s.on_announced(6 * NS, False, 6 * NS) == Emit() and s.start_ns == 5 * NS
    assert s.log[-1] == ('info', 'active_trajectory is not this reference: its start is not '
                                 'followed')
    other = from_reference(Circle(radius=2.5), s.duration, 0.05)
    assert not s.is_ours(other)
    # ours as it comes back through the message: times to the ns, heading unwrapped by 2 pi
    back = SampledTrajectory.from_points(
        p._replace(t=round(p.t * NS) / NS, theta=p.theta + 2.0 * math.pi)
        for p in s.sampled().points)
    assert s.is_ours(back)
    shifted = SampledTrajectory.from_points(p._replace(t=p.t + 0.01) for p in back.points)
    assert not s.is_ours(shifted)


def test_a_start_at_clock_zero_is_sent_as_start_now_and_the_announced_one_followed() -> None:
    s = _sched(start_mode='time', start_time=0.0)
    assert s.begin().trajectory and s.trajectory()[1] == 0   # 0: "start now"
    assert s.tick(2 * NS).points[0].from_start == 2 * NS     # until announced: from clock 0
    assert s.on_announced(2 * NS + 130 * MS, True, 2 * NS + 140 * MS) == Emit(path=True)
    p = s.tick(2 * NS + 150 * MS).points[0]
    assert p.from_start == 20 * MS and _dist(p.ref, Circle().sample(0.02)) == 0.0


def test_lockstep_counts_from_the_first_odometry() -> None:
    s = _sched(condition2(), lockstep=True, dt=0.01)
    first = s.on_odometry(70 * MS)                           # the robot's clock started late
    assert first.trajectory and s.trajectory()[1] == 70 * MS
    assert first.points[0].from_start == 0 and first.points[0].ref == condition2().sample(0.0)
    p = s.on_odometry(100 * MS + 2).points[0]                # 3 periods (and 2 ns) later
    assert p.stamp == 100 * MS + 2 and p.ref.t == 3 * 0.01
    assert p.ref == condition2().sample(3 * 0.01)
    timed = _sched(condition2(), lockstep=True, dt=0.01, start_mode='time', start_time=0.05)
    assert timed.begin().trajectory
    assert timed.on_odometry(40 * MS) == Emit()              # before the start: no point
    assert timed.on_odometry(70 * MS).points[0].ref == condition2().sample(0.02)


# the controller ------------------------------------------------------------------------------

def _announced(loop: ControllerLoop) -> list[int]:
    seen: list[int] = []

    def note(act: ActiveTrajectory) -> None:
        assert act.start is not None
        seen.append(act.start)

    loop.on_activate = note
    return seen


def test_a_start_already_past_is_sampled_at_the_odometry_stamp_not_re_based() -> None:
    loop = _loop(cmd_vel_mode=True)
    seen = _announced(loop)
    traj = from_reference(Circle(), 20.0, 0.05)
    state = (2.0, 0.0, math.pi / 2, 0.0, 0.0)
    start = 7 * NS
    loop.on_trajectory(start, 'odom', traj)                 # received 180 ms after its start
    stamp = start + 180 * MS
    loop.on_odometry(stamp, state, 'odom', 0.0)
    step = loop.tick(stamp, 0.0)
    assert step.ref is not None and step.ref.t == pytest.approx(0.18, abs=1e-12)
    assert _dist(step.ref, Circle().sample(0.18)) < 1e-9
    assert seen == [start]                                   # announced: the start sent
    assert any(text == 'tracking the trajectory from 7.000 s' for _, text in loop.log)


def test_a_future_start_waits_and_start_zero_is_resolved_and_announced() -> None:
    loop = _loop()
    seen = _announced(loop)
    loop.on_trajectory(3 * NS, 'odom', from_reference(Circle(), 20.0, 0.05))
    state = (2.0, 0.0, math.pi / 2, 0.0, 0.0)
    loop.on_odometry(2 * NS, state, 'odom', 0.0)
    assert loop.tick(2 * NS, 0.0).ref is None and seen == []
    loop.on_odometry(3 * NS + 20 * MS, state, 'odom', 0.0)
    assert loop.tick(3 * NS + 20 * MS, 0.0).ref.t == pytest.approx(0.02, abs=1e-12)
    assert seen == [3 * NS]
    loop.on_trajectory(0, 'odom', from_reference(Circle(radius=2.5), 20.0, 0.05))
    loop.on_odometry(3 * NS + 40 * MS, state, 'odom', 0.0)
    assert loop.tick(3 * NS + 40 * MS, 0.0).ref.t == 0.0
    assert seen == [3 * NS, 3 * NS + 40 * MS]               # the resolved start, announced


# the two chained -----------------------------------------------------------------------------

@pytest.mark.parametrize('mode', ['odom', 'immediate', 'time'])
def test_stream_and_tracked_reference_are_one_reference(mode: str) -> None:
    """
    A 50 Hz robot, the 100 Hz publisher, the trajectory delivered 170 ms late.

    Every streamed point equals the tracked trajectory (the announced one at
    its announced start) at the point's stamp, and every control step's
    reference equals the publisher's reference at the step's stamp. One
    control period (10 ms) between them is 1 cm on this 1 m/s circle.
    """
    t0 = 40 * NS + 3 * MS                                    # the robot's first odometry
    sched = _sched(start_mode=mode, start_time=40.2, duration=6.0)
    loop = _loop(cmd_vel_mode=True)
    active: list[ActiveTrajectory] = []
    loop.on_activate = active.append
    latency = 170 * MS
    inbox = [(t0 - 500 * MS, e) for e in (sched.begin(),) if e.trajectory]
    delivered = False
    worst_stream = worst_step = 0.0
    points = steps = 0
    for now in range(t0 - 500 * MS, t0 + 5 * NS, MS):
        out: list[Emit] = []
        if (now - t0) % (20 * MS) == 0 and now >= t0:         # odometry, 50 Hz
            out.append(sched.on_odometry(now))
            loop.on_odometry(now, (2.0, 0.0, math.pi / 2, 0.0, 0.0), 'odom', now / NS)
            step = loop.tick(now, now / NS)
            if step.ref is not None:
                start = sched.start_ns
                assert start is not None
                want = sched.reference_at((now - start) / NS)
                worst_step = max(worst_step, _dist(step.ref, want))
                steps += 1
        if now % (10 * MS) == 0:                             # the publisher's tick, 100 Hz
            out.append(sched.tick(now))
        inbox += [(now, e) for e in out if e.trajectory]
        if not delivered and inbox and now >= inbox[0][0] + latency:
            sampled, stamp = sched.trajectory()
            loop.on_trajectory(stamp, 'odom', sampled)
            delivered = True
        if active and active[-1].start != sched.start_ns and now % (7 * MS) == 0:
            act = active[-1]
            assert act.start is not None
            sched.on_announced(act.start, sched.is_ours(act.traj), now)
        for e in out:
            for p in e.points:
                if active and sched.start_ns == active[-1].start:
                    act = active[-1]
                    assert act.start is not None
                    tracked = act.traj.sample((p.stamp - act.start) / NS)
                    worst_stream = max(worst_stream, _dist(p.ref, tracked))
                    points += 1
    assert points > 400 and steps > 200
    assert worst_stream < 1e-6, worst_stream
    assert worst_step < 1e-6, worst_step
    assert [a.start for a in active] == [sched.t_start_ns]   # tracked from the start sent


def test_the_start_waits_for_odometry_only_where_the_first_odometry_decides_it() -> None:
    assert _sched(start_mode='odom').waits_for_odometry()
    assert not _sched(start_mode='time').waits_for_odometry()
    assert not _sched(start_mode='immediate').waits_for_odometry()   # its first tick
    assert _sched(start_mode='immediate', lockstep=True).waits_for_odometry()
    assert not _sched(start_mode='time', lockstep=True).waits_for_odometry()
    s = _sched(start_mode='odom')
    s.on_odometry(NS)
    assert not s.waits_for_odometry()
