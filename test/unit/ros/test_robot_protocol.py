"""
The robot loops' one command protocol (ros/robot_protocol.py) on a step that only counts.

A subclass of ``RobotProtocol`` whose step records what it was asked
(``now``, stopped) and whose state is the step count: lockstep steps only on
the answer to the last odometry and ignores an answer to an earlier one; a
free-running command older than the timeout stops the robot, said once; an
unanswered odometry is resent once ``lockstep_resend`` passed; the run ends
after ``max_duration``; a non-finite state ends a lockstep run; non-finite
and absurd commands are ignored, each warning throttled. ``RobotLoop`` and
``PhysicalLoop`` take every decision from it (neither defines one again).
"""

from __future__ import annotations

import pytest
from smc_tracker.interface import sec_to_ns
from smc_tracker.physical.loop import PhysicalLoop
from smc_tracker.ros.robot_loop import OdomOut, RobotLoop
from smc_tracker.ros.robot_protocol import ABSURD, ProtocolConfig, RobotProtocol

DT = 0.01
MS = 1_000_000   # [ns]


class Counter(RobotProtocol[OdomOut]):
    """The protocol on a step that records its arguments; the state is (k, 0, 0, 0, 0)."""

    def __init__(self, cfg: ProtocolConfig) -> None:
        """Not started; nothing asked yet."""
        super().__init__(cfg)
        self.asked: list[tuple[int, bool]] = []
        self.poison = False            # the next state is not finite

    def _dynamics(self, now: int, stopped: bool) -> None:
        self.asked.append((now, stopped))

    def _record(self, stamp: int) -> OdomOut:
        return OdomOut(stamp, (float(self.k), 0.0, 0.0, 0.0, 0.0))

    def _not_finite(self) -> tuple[float, ...] | None:
        return (float('nan'),) if self.poison else None


def _counter(**kw: object) -> Counter:
    return Counter(ProtocolConfig(**{'dt': DT, **kw}))  # type: ignore[arg-type]


def test_lockstep_steps_once_per_answer_and_ignores_an_answer_to_an_earlier_odometry() -> None:
    loop = _counter(lockstep=True, sim_clock=True)
    assert loop.on_command((1.0, 1.0), None, 0, 0.0) is None     # before the start: no step
    assert loop.start(0, 0.0) == OdomOut(0, (0.0,) * 5) and loop.awaiting
    out = loop.on_command((1.0, 1.0), 0, 0, 0.1)                 # answers odom(0)
    assert out == OdomOut(10 * MS, (1.0, 0.0, 0.0, 0.0, 0.0)) and loop.awaiting
    assert loop.on_command((1.0, 1.0), 0, 0, 0.2) is None        # answers odom(0) again
    assert loop.on_command((2.0, 2.0), None, 0, 0.3) == OdomOut(20 * MS, (2.0,) + (0.0,) * 4)
    assert loop.asked == [(0, False), (0, False)] and loop.cmd == (2.0, 2.0)
    assert loop.step(0, 0.4) is None                             # no free-running step


def test_a_command_older_than_the_timeout_stops_the_robot_and_is_said_once() -> None:
    loop = _counter(sim_clock=True, command_timeout=0.05)
    loop.start(0, 0.0)
    assert loop.state_text() == 'waiting for commands'
    loop.on_command((1.0, 1.0), None, 0, 0.0)                    # in force from stamp 0
    for _ in range(8):
        loop.step(0, 0.0)
    # steps at k = 0 ... 5 (stamps 0 ... 50 ms) are within 50 ms; from k = 6 it is stale
    assert [s for _, s in loop.asked] == [False] * 6 + [True] * 2
    assert loop.log == [('warning', 'command timeout: braking to rest')]
    assert loop.state_text() == 'braking' and loop.k == 8


def test_an_unanswered_odometry_is_resent_once_lockstep_resend_passed() -> None:
    loop = _counter(lockstep=True, sim_clock=True, lockstep_resend=1.0)
    assert loop.resend(0, 5.0) is None                           # not started
    loop.start(0, 0.0)
    assert loop.resend(0, 1.0) is None                           # not more than 1 s
    assert loop.resend(0, 1.5) == OdomOut(0, (0.0,) * 5)
    assert loop.resend(0, 2.0) is None                           # 0.5 s after the resend
    assert len(loop.log) == 1 and 'resending the odometry' in loop.log[0][1]
    loop.on_command((0.0, 0.0), 0, 0, 2.1)
    assert loop.resend(0, 9.0) is not None and loop.k == 1       # now odom(1) is unanswered


def test_the_run_ends_after_max_duration_logged_once() -> None:
    loop = _counter(max_duration=0.03)
    loop.start(0, 0.0)
    loop.on_command((0.5, 0.5), None, 0, 0.0)
    outs = [loop.step(i * 10 * MS, 0.0) for i in range(1, 6)]
    assert [o is not None for o in outs] == [True, True, True, False, False]
    assert loop.k == 3 and loop.finished and loop.state_text() == 'finished'
    assert loop.log == [('info', 'max_duration 0.03 s reached after 3 steps')]


def test_lockstep_answer_at_the_end_makes_no_step_and_awaits_nothing() -> None:
    loop = _counter(lockstep=True, sim_clock=True, max_duration=0.02)
    loop.start(0, 0.0)
    assert loop.on_command((0.0, 0.0), None, 0, 0.0) is not None and loop.awaiting
    assert loop.on_command((0.0, 0.0), None, 0, 0.0) is not None and not loop.awaiting
    assert loop.on_command((0.0, 0.0), None, 0, 0.0) is None and loop.k == 2


def test_a_non_finite_state_ends_a_lockstep_run() -> None:
    loop = _counter(lockstep=True, sim_clock=True)
    loop.start(0, 0.0)
    loop.poison = True
    assert loop.on_command((1.0, 1.0), None, 0, 0.0) is None
    assert loop.finished and loop.log[-1][0] == 'error' and 'not finite' in loop.log[-1][1]


@pytest.mark.parametrize('bad', [(float('nan'), 0.0), (0.0, float('inf')),
                                 (2 * ABSURD, 0.0), (0.0, -2 * ABSURD)])
def test_non_finite_and_absurd_commands_are_ignored_each_warning_throttled(
        bad: tuple[float, float]) -> None:
    loop = _counter(command_timeout=0.0)
    loop.start(0, 0.0)
    for wall in (0.0, 0.5, 1.0):
        assert loop.on_command(bad, None, 0, wall) is None
    assert loop.cmd is None and loop.last_cmd_wall is None
    assert len(loop.log) == 2                                    # at 0 s and at 1 s
    loop.on_command((0.1, 0.2), None, sec_to_ns(0.1), 1.2)
    assert loop.cmd == (0.1, 0.2) and loop.cmd_time_ns == sec_to_ns(0.1)


def test_both_robot_loops_take_every_decision_from_the_protocol() -> None:
    decisions = ('on_command', 'stale', 'integrate', 'at_end', 'start', 'step', 'resend',
                 '_advance', 'state_text', 'stamp_ns', 'sim_time', '_out', '_throttled')
    for cls in (RobotLoop, PhysicalLoop):
        assert issubclass(cls, RobotProtocol)
        assert [d for d in decisions if d in vars(cls)] == [], cls.__name__
