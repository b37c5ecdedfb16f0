"""
The controller's output policy (ros/command_gate.py, ros/watchdog.py) on an injected clock.

The node publishes what these classes let through; here the steady clock is
a number and the commands are counted: a stop goes out ``stop_repeats``
times, then nothing until tracking resumes; an idle controller publishes no
command at all; ``at_end: stop`` ends in silence at the goal while ``hold``
keeps commanding; the lockstep run's first command waits for its readers.
"""

from __future__ import annotations

import math

import pytest
from smc_tracker import interface as cv
from smc_tracker.core.references import Circle
from smc_tracker.core.trajectory import from_reference
from smc_tracker.params import controller_params_from, defaults
from smc_tracker.ros.command_gate import CommandGate, ReaderGate
from smc_tracker.ros.controller_loop import ControllerLoop, LoopConfig, Step
from smc_tracker.ros.watchdog import Watchdog

NS = 1_000_000_000
DT = 0.01


class FakeClock:
    """A steady clock [s] that moves only when told."""

    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def _loop(**kw: object) -> ControllerLoop:
    cfg = LoopConfig(**{'dt': DT, 'cmd_vel_mode': True, 'odom_timeout': 0.3,
                        **kw})  # type: ignore[arg-type]
    return ControllerLoop(controller_params_from(defaults('smc_controller')).with_(dt=DT), cfg)


class Controller:
    """The node's output path on plain classes: loop steps -> at_end -> gate -> 'published'."""

    def __init__(self, repeats: int, at_end: str = 'hold', lockstep: bool = False) -> None:
        self.clock = FakeClock()
        self.loop = _loop(lockstep=lockstep)
        self.gate = CommandGate(repeats, 'cmd_vel')
        self.watchdog = Watchdog(DT, self.clock)
        self.at_end, self.lockstep = at_end, lockstep
        self.published: list[bool] = []   # one entry per command published: is it a stop

    def emit(self, step: Step) -> None:
        stop = step.cmd is None
        if not stop and self.gate.stops_at_end(
                self.at_end, self.lockstep, step.held,
                step.held and self.loop.trajectory_over(step.stamp)):
            stop = True
        if self.gate.admit(stop):
            self.published.append(stop)

    def odometry(self, stamp: int, state: tuple[float, ...]) -> Step:
        """Take an odometry message at ``stamp`` [ns] and answer it by a step (trigger: odom)."""
        assert self.loop.on_odometry(stamp, state, 'odom', self.clock(), stamp)
        step = self.loop.tick(stamp, self.watchdog.ticked())
        self.emit(step)
        return step

    def watchdog_check(self, stamp: int) -> int | None:
        """One steady-clock check; return the status it published (None: nothing)."""
        wall = self.watchdog.idle()
        if wall is None:
            return None
        status, detail = self.loop.watchdog_status(wall)
        if not self.watchdog.due(wall, status):
            return None
        self.emit(self.loop.stop(stamp, status, detail))
        return status


ON_CIRCLE = (2.0, 0.0, math.pi / 2, 0.0, 0.0)   # the circle's first pose, at rest


@pytest.mark.parametrize('repeats', [0, 1, 3, 7])
def test_a_stale_odometry_sends_exactly_stop_repeats_stops_then_silence(repeats: int) -> None:
    c = Controller(repeats)
    c.loop.on_trajectory(0, 'odom', from_reference(Circle(), 30.0, 0.05))
    for k in range(20):
        c.clock.t += DT
        assert c.odometry(k * 10_000_000, ON_CIRCLE).status == cv.STATUS_TRACKING
    assert c.published == [False] * 20 and c.gate.tracking_since_stop
    statuses = []
    for _ in range(400):   # 4 s without odometry, a check every 10 ms
        c.clock.t += DT
        statuses.append(c.watchdog_check(20 * 10_000_000))
    published = [s for s in statuses if s is not None]
    # the watchdog publishes the stale status once per wait period; the gate lets through
    # stop_repeats stops of them, then no command at all
    assert set(published) == {cv.STATUS_ODOM_STALE} and len(published) > repeats + 5
    assert c.published == [False] * 20 + [True] * repeats
    assert c.gate.sent == 20 + repeats
    assert c.gate.tracking_since_stop is (repeats == 0)   # 0: no stop ever ended it
    # tracking resumes with the next odometry: a command at once, and the count starts again
    c.clock.t += DT
    assert c.odometry(1000 * 10_000_000, ON_CIRCLE).status == cv.STATUS_TRACKING
    assert c.published[-1] is False and c.gate.stops_sent == 0


def test_an_idle_controller_publishes_no_command() -> None:
    c = Controller(3)
    statuses = []
    for _ in range(300):   # 3 s: no odometry, no trajectory
        c.clock.t += DT
        statuses.append(c.watchdog_check(0))
    # the waiting status is published (controller_state) every wait period; no command
    waiting = [s for s in statuses if s is not None]
    assert waiting and set(waiting) == {cv.STATUS_WAITING}
    assert c.published == [] and c.gate.sent == 0 and not c.gate.tracked
    assert c.gate.final_stops() == 0   # never moved the robot: no final stop either


def test_final_stops_after_tracking_and_silence_after_a_deactivation() -> None:
    gate = CommandGate(3)
    assert gate.admit(False) and gate.tracked
    for _ in range(3):
        assert gate.admit(True)
    assert not gate.admit(True)
    assert gate.final_stops() == 3              # let through again, stop_repeats of them
    assert [gate.admit(True) for _ in range(4)] == [True, True, True, False]
    assert CommandGate(0).final_stops() == 0   # never tracked
    zero = CommandGate(0)
    zero.admit(False)
    assert zero.final_stops() == 1 and not zero.admit(True)   # 0: the state only, no stop
    gate.admit(False)
    gate.silence()                              # one zero command sent by the caller
    assert not gate.admit(True) and not gate.tracking_since_stop
    assert gate.admit(False)


def _at_end_run(at_end: str, lockstep: bool = False) -> Controller:
    """4 s of a 1 s circle with the robot on its reference (held at the end), 100 Hz."""
    circle = Circle(duration=1.0)
    c = Controller(3, at_end, lockstep)
    c.loop.on_trajectory(0, 'odom', from_reference(circle, 1.0, 0.01))
    for k in range(400):
        r = circle.sample(min(k * DT, 1.0))
        at_rest = k * DT > 1.0
        c.clock.t += DT
        c.odometry(k * 10_000_000, (r.x, r.y, r.theta, 0.0 if at_rest else r.v,
                                    0.0 if at_rest else r.w))
    return c


def test_at_end_stop_sends_stop_repeats_stops_at_the_goal_then_nothing() -> None:
    c = _at_end_run('stop')
    first_stop = c.published.index(True)
    assert first_stop > 90 and not any(c.published[:first_stop])   # tracked to the end
    assert c.published[first_stop:] == [True] * 3                 # then 3 stops, silence
    assert c.gate.sent == first_stop + 3


def test_at_end_hold_keeps_commanding_and_lockstep_ignores_stop() -> None:
    for c in (_at_end_run('hold'), _at_end_run('stop', lockstep=True)):
        assert True not in c.published and len(c.published) == c.loop.steps


def test_at_end_stop_is_only_for_a_held_step_past_the_end_outside_lockstep() -> None:
    stops = [(held, over, lockstep) for held in (False, True) for over in (False, True)
             for lockstep in (False, True)
             if CommandGate.stops_at_end('stop', lockstep, held, over)]
    assert stops == [(True, True, False)]   # held at rest mid-way (a pause): not a stop
    assert not CommandGate.stops_at_end('hold', False, True, True)


def test_at_end_takes_only_its_choices() -> None:
    with pytest.raises(ValueError, match=r"at_end must be one of \('hold', 'stop'\), got 'halt'"):
        CommandGate.stops_at_end('halt', False, True, True)
    with pytest.raises(ValueError, match='stop_repeats must be an integer >= 0, got -1'):
        CommandGate(-1)


def test_the_lockstep_reader_gate_opens_once_both_topics_have_their_readers() -> None:
    gate = ReaderGate(2, 1)
    asked: list[tuple[int, int]] = []

    def counts(have: tuple[int, int]) -> bool:
        return gate.check(lambda: asked.append(have) or have)

    assert not counts((0, 0)) and not counts((1, 1)) and not counts((2, 0))
    assert gate.have == (2, 0)
    assert counts((2, 1)) and gate.open
    n = len(asked)
    assert counts((0, 0))          # once open it stays open (a reader that left later)
    assert len(asked) == n         # and the counts are not asked again
    assert ReaderGate(1, 0).check(lambda: (1, 0))
    with pytest.raises(ValueError, match='lockstep_state_subscribers must be an integer >= 0'):
        ReaderGate(1, -1)
