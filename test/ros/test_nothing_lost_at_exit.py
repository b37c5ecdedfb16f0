"""
Nothing published is lost when a node exits before a slow reader has taken it.

A CI run of ``smc-tracker run --lockstep`` recorded only 191 of the 201
odometry messages of its first 2 s: the robot, stopped at the end, exited
while the recorder had not acknowledged the last ones, and a reliable message
a writer has not delivered dies with it. Here the recorder is made slow on
purpose (SIGSTOP: it neither takes nor acknowledges anything) while the robot
publishes; then the robot is stopped, then the recorder. The bag must hold
every odometry message the robot sent, up to its last, with no gap:

- the robot waits at exit for its readers' acknowledgements
  (``node_main.wait_for_acks``), so the backlog reaches the recorder's reader
  (the real-time robot's budget, ``ACK_WAIT``, is the same wait, shorter: a
  recorder resumed within it cannot be timed under load, so only the lockstep
  wait runs over DDS here);
- in lockstep, where nothing may be lost, it waits longer (``ACK_WAIT_LOCKSTEP``,
  8 s, not 2 s): a reader starved of CPU acknowledged 3000 messages only after
  up to 5.9 s, and a CI run's lockstep bag held 1574 odometry messages for at
  least 1700 steps. Checked with a lockstep robot that a probe answers (as a
  controller would) and a recorder stopped for longer than the real-time wait;
- the recorder, stopped with a backlog still in its reader, takes it all
  before it closes the bag (``node_main.drain``), not a fixed number of spins,
  and once no publisher is left, not a fixed time either (checked on a
  stand-in executor and an injected clock: a backlog made over DDS by a
  stopped recorder could not be timed reliably against the robot's exit).
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import time

from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.qos import QoSProfile
from ros_helpers import claim_domain, start_node, stop_node, TestGraph, wait_for
from rosbags.highlevel import AnyReader
from smc_tracker.interface import LOCKSTEP_RECORDER_DEPTH
from smc_tracker.launcher.processes import STOP_TIMEOUT
from smc_tracker.ros.node_main import (ack_budget, ACK_WAIT, ACK_WAIT_LOCKSTEP, drain,
                                       DRAIN_QUIET)
from smc_tracker.wire.decode import time_to_ns
from std_msgs.msg import Float64MultiArray

# needs the ROS 2 Python packages (rclpy, messages); DDS only on localhost; the robot's
# exit is bounded by what causes it (a stopped reader cannot acknowledge): load-tolerant
pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]

HANG = 120.0   # [s] only a hang takes this long

DT_NS = 10_000_000   # [ns] the robot's default step (dt 0.01 s)


def _bag_odom_stamps(bag: Path) -> np.ndarray:
    with AnyReader([bag]) as reader:
        cons = [c for c in reader.connections if c.topic == '/odom']
        stamps = [time_to_ns(reader.deserialize(raw, c.msgtype).header.stamp)
                  for c, _, raw in reader.messages(connections=cons)]
    return np.array(stamps, dtype=np.int64)


def _check_bag(bag: Path, last: int, log: Path, least: int) -> None:
    """Check the bag's odometry: more than ``least`` messages, no gap, up to the stamp ``last``."""
    stamps = _bag_odom_stamps(bag)
    assert len(stamps), log.read_text()
    gaps = np.flatnonzero(np.diff(stamps) != DT_NS)
    print(f'bag: {len(stamps)} odometry messages, {1e-9 * (stamps[-1] - stamps[0]):.2f} s, '
          f'gaps {len(gaps)}; last stamp: the probe {last}, the bag {stamps[-1]}')
    assert len(stamps) > least, (len(stamps), least)   # more than before the stall
    # (its first stamp is not checked: the robot starts once it has matched the recorder's
    # reader, and that reader may learn of the robot's writer some steps later, on a loaded
    # machine; the exit is what is checked here)
    assert not len(gaps), [(int(stamps[i]), int(stamps[i + 1])) for i in gaps[:5]]
    assert stamps[-1] == last, 'the bag ends before the last odometry the robot sent'


LOCKSTEP_STALL = ACK_WAIT + 1.0   # [s] longer than the real-time wait, shorter than lockstep's


class _Lockstep:
    """A stand-in controller: answers each odometry with a zero torque command."""

    def __init__(self, g: TestGraph) -> None:
        self.odom: list[Odometry] = []
        self.pub = g.node.create_publisher(Float64MultiArray, '/wheel_torques', 10)
        self.sub = g.node.create_subscription(Odometry, '/odom', self._on_odom,
                                              QoSProfile(depth=1000))

    def _on_odom(self, msg: Odometry) -> None:
        self.odom.append(msg)
        self.pub.publish(Float64MultiArray(data=[0.0, 0.0]))


def test_the_lockstep_budget_is_longer_and_within_the_stop_timeout() -> None:
    class _Node:
        def __init__(self, lockstep: bool) -> None:
            self.lockstep = lockstep
    assert ack_budget([_Node(False)]) == ACK_WAIT   # type: ignore[list-item]
    assert ack_budget([_Node(False), _Node(True)]) == ACK_WAIT_LOCKSTEP   # type: ignore[list-item]
    # the CLI sends SIGTERM after STOP_TIMEOUT: a node still waiting would be cut short
    assert ACK_WAIT < LOCKSTEP_STALL < ACK_WAIT_LOCKSTEP < STOP_TIMEOUT


def test_a_lockstep_robot_waits_for_a_recorder_stalled_longer_than_the_real_time_wait(
        tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    log = tmp_path / 'recorder.log'
    with claim_domain() as d:
        # the recorder as `smc-tracker run --lockstep` configures it (a deep reader)
        rec = start_node('smc_tracker.ros.recorder_node', None, d,
                         extra_params={'bag_path': str(bag), 'topics': ['odom'],
                                       'qos': [f'reliable,volatile,{LOCKSTEP_RECORDER_DEPTH}']},
                         log_path=log)
        # lockstep: odometry readers recorder and probe; the probe's answers step the robot
        robot = start_node('smc_tracker.ros.robot_node', None, d,
                           extra_params={'lockstep': True, 'use_sim_time': True,
                                         'publish_clock': True, 'lockstep_subscribers': 2},
                           log_path=tmp_path / 'robot.log')
        resumed = False
        try:
            with TestGraph(d) as g:
                ctl = _Lockstep(g)
                assert wait_for(lambda: len(ctl.odom) >= 100, HANG, g.spin_once), 'no odometry'
                os.kill(rec.pid, signal.SIGSTOP)
                # (the loop may go on or not: a stopped reader held the writer in some runs)
                g.spin_for(0.3)
                robot.send_signal(signal.SIGINT)
                t0 = time.monotonic()
                while time.monotonic() - t0 < LOCKSTEP_STALL:
                    g.spin_once()
                    assert robot.poll() is None, (
                        f'the lockstep robot exited {time.monotonic() - t0:.2f} s after SIGINT '
                        'while its reader had not acknowledged')
                os.kill(rec.pid, signal.SIGCONT)
                resumed = True
                assert wait_for(lambda: robot.poll() is not None, HANG, g.spin_once)
                _take_all(g, ctl.odom)   # acknowledged: in the probe's reader already
                last = max(time_to_ns(m.header.stamp) for m in ctl.odom)
        finally:
            if not resumed:
                os.kill(rec.pid, signal.SIGCONT)
            robot_code = stop_node(robot)
            rec_code = stop_node(rec, 60.0)
    assert (robot_code, rec_code) == (0, 0), log.read_text()
    _check_bag(bag, last, log, 99)


def _take_all(g: TestGraph, box: list) -> None:
    """Spin until ten spins in a row take nothing (what is left in the reader is taken)."""
    idle = 0
    while idle < 10:
        n = len(box)
        g.spin_once()
        idle = idle + 1 if len(box) == n else 0


class _Clock:
    """A clock [s] that only the stand-in executors move."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


class _Backlog:
    """
    An executor stand-in: each spin takes one queued message, then ``more`` new ones come.

    Taking one moves the clock by ``cost`` [s]; an empty spin waits its whole timeout.
    """

    def __init__(self, clock: _Clock, queued: int, more: int = 0, cost: float = 0.0) -> None:
        self.clock, self.queued, self.more, self.cost, self.taken = clock, queued, more, cost, 0

    def spin_once(self, timeout_sec: float) -> None:
        self.queued += self.more
        if self.queued:
            self.queued -= 1
            self.taken += 1
            self.clock.now += self.cost
        else:
            self.clock.now += timeout_sec


def test_drain_takes_a_whole_backlog_and_stops_when_quiet_or_at_its_limit() -> None:
    # times on an injected clock: 1/1024 s a message, binary-exact sums
    cost = 2.0 ** -10
    # a backlog of 500 queued messages (a recorder far behind a lockstep run) is taken whole,
    # where the former 30 fixed spins took 30; then DRAIN_QUIET without one ends the drain
    clock = _Clock()
    ex = _Backlog(clock, 500, cost=cost)
    drain(ex, lambda: ex.taken, ok=lambda: True, clock=clock)   # type: ignore[arg-type]
    assert (ex.taken, ex.queued) == (500, 0)
    assert DRAIN_QUIET <= clock.now - 500 * cost < DRAIN_QUIET + 0.011, clock.now
    # publishers that never stop (a real robot's odometry): the drain ends at its limit
    clock = _Clock()
    ex = _Backlog(clock, 0, more=1, cost=cost)
    drain(ex, lambda: ex.taken, most=0.5, ok=lambda: True, clock=clock)   # type: ignore[arg-type]
    assert clock.now == 0.5 and ex.taken == 512
    # no publisher left (the graph stopped first): a backlog that takes longer than the
    # limit to write out (a starved recorder: 300 messages of 5 ms) is still taken whole,
    # then quiet ends it
    clock = _Clock()
    ex = _Backlog(clock, 300, cost=5 * cost)
    asked: list[bool] = []
    drain(ex, lambda: ex.taken, most=0.5, ok=lambda: True,   # type: ignore[arg-type]
          sources=lambda: asked.append(False) or False, clock=clock)
    assert (ex.taken, ex.queued) == (300, 0)
    assert len(asked) == 1   # the graph is asked once, not on every spin of the backlog
    assert clock.now >= 300 * 5 * cost + DRAIN_QUIET
    # the same backlog with publishers still there is cut at the limit
    clock = _Clock()
    ex = _Backlog(clock, 300, cost=5 * cost)
    drain(ex, lambda: ex.taken, most=0.5, ok=lambda: True,   # type: ignore[arg-type]
          sources=lambda: True, clock=clock)
    assert ex.taken == round(0.5 / (5 * cost)) + 1, ex.taken
