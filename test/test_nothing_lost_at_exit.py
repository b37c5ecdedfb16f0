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
  (``node_main.wait_for_acks``), so the backlog reaches the recorder's reader;
- the recorder, stopped with a backlog still in its reader, takes it all
  before it closes the bag (``node_main.drain``), not a fixed number of spins
  (checked on a stand-in executor: a backlog made over DDS by a stopped
  recorder could not be timed reliably against the robot's exit).
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import time

from nav_msgs.msg import Odometry
import numpy as np
import pytest
from ros_helpers import claim_domain, start_node, stop_node, TestGraph, wait_for
from rosbags.highlevel import AnyReader
from smc_tracker.ros.conversions import time_to_ns
from smc_tracker.ros.node_main import drain, DRAIN_QUIET

# needs the ROS 2 Python packages (rclpy, messages); DDS only on localhost
pytestmark = pytest.mark.ros

DT_NS = 10_000_000   # [ns] the robot's default step (dt 0.01 s)
STALL = 0.5          # [s] the recorder is stopped this long while the robot publishes


def _bag_odom_stamps(bag: Path) -> np.ndarray:
    with AnyReader([bag]) as reader:
        cons = [c for c in reader.connections if c.topic == '/odom']
        stamps = [time_to_ns(reader.deserialize(raw, c.msgtype).header.stamp)
                  for c, _, raw in reader.messages(connections=cons)]
    return np.array(stamps, dtype=np.int64)


def test_a_stalled_recorder_gets_every_message_of_an_exiting_robot(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    with claim_domain() as d:
        rec = start_node('smc_tracker.ros.recorder_node', None, d,
                         extra_params={'bag_path': str(bag), 'topics': ['odom']},
                         log_path=tmp_path / 'recorder.log')
        # a writer history deep enough for the stall (the default 10 would overwrite
        # what the stopped reader has not acknowledged: that loss is KEEP_LAST's);
        # publish_clock: the robot's own time, so the odometry stamps are k dt
        robot = start_node('smc_tracker.ros.robot_node', None, d,
                           extra_params={'start_subscribers': 2, 'publish_clock': True,
                                         'qos_overrides./odom.publisher.depth': 1000},
                           log_path=tmp_path / 'robot.log')
        resumed = False
        try:
            with TestGraph(d) as g:
                odom = g.subscribe('/odom', Odometry)
                # a second of odometry first: the recorder's reader has matched on its side
                # too (the robot starts once it sees its two readers, recorder and probe;
                # a reader can learn of the writer tens of ms after the writer of it)
                assert wait_for(lambda: len(odom) >= 100, 30.0, g.spin_once), 'no odometry'
                os.kill(rec.pid, signal.SIGSTOP)
                g.spin_for(STALL)
                robot.send_signal(signal.SIGINT)
                time.sleep(0.3)
                assert robot.poll() is None, 'the robot exited before its reader acknowledged'
                os.kill(rec.pid, signal.SIGCONT)
                resumed = True
                assert wait_for(lambda: robot.poll() is not None, 10.0, g.spin_once)
                g.spin_for(0.3)
                last = max(time_to_ns(m.header.stamp) for m in odom)
        finally:
            if not resumed:
                os.kill(rec.pid, signal.SIGCONT)
            robot_code = stop_node(robot)
            rec_code = stop_node(rec, 15.0)
    assert (robot_code, rec_code) == (0, 0), (tmp_path / 'recorder.log').read_text()
    stamps = _bag_odom_stamps(bag)
    assert len(stamps), (tmp_path / 'recorder.log').read_text()
    gaps = np.flatnonzero(np.diff(stamps) != DT_NS)
    print(f'bag: {len(stamps)} odometry messages, {1e-9 * (stamps[-1] - stamps[0]):.2f} s, '
          f'gaps {len(gaps)}; last stamp: the probe {last}, the bag {stamps[-1]}')
    assert len(stamps) > STALL * 1e9 / DT_NS   # more than the stall alone (50 messages)
    assert not len(gaps), [(int(stamps[i]), int(stamps[i + 1])) for i in gaps[:5]]
    assert stamps[-1] == last, 'the bag ends before the last odometry the robot sent'


class _Backlog:
    """An executor stand-in: each spin takes one queued message, then ``more`` new ones come."""

    def __init__(self, queued: int, more: int = 0) -> None:
        self.queued, self.more, self.taken = queued, more, 0

    def spin_once(self, timeout_sec: float) -> None:
        self.queued += self.more
        if self.queued:
            self.queued -= 1
            self.taken += 1
        else:
            time.sleep(timeout_sec)


def test_drain_takes_a_whole_backlog_and_stops_when_quiet_or_at_its_limit() -> None:
    # a backlog of 500 queued messages (a recorder far behind a lockstep run) is taken whole,
    # where the former 30 fixed spins took 30; then 0.2 s without one ends the drain
    ex = _Backlog(500)
    t0 = time.monotonic()
    drain(ex, lambda: ex.taken, ok=lambda: True)   # type: ignore[arg-type]
    quiet = time.monotonic() - t0
    assert (ex.taken, ex.queued) == (500, 0)
    assert DRAIN_QUIET <= quiet < DRAIN_QUIET + 1.0, quiet
    # publishers that never stop (a real robot's odometry): the drain ends at its limit
    ex = _Backlog(0, more=1)
    t0 = time.monotonic()
    drain(ex, lambda: ex.taken, most=0.5, ok=lambda: True)   # type: ignore[arg-type]
    assert 0.5 <= time.monotonic() - t0 < 1.5
    assert ex.taken > 0
