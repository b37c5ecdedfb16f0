"""
Issue 12 on the real nodes over DDS: a quiet idle controller, QoS overrides, /diagnostics.

- idle: 0 messages on the command topic during 5 s without inputs; after the
  odometry goes stale exactly ``stop_repeats`` zero commands, then silence;
  tracking again when it comes back, and ``stop_repeats`` final stops on SIGINT;
- a robot publishing best-effort odometry is tracked once
  ``qos_overrides./odom.subscription.reliability: best_effort`` is set; without
  it the controller's log says why nothing arrives;
- ``/diagnostics`` from the controller and the robot, whose level goes to ERROR
  while the odometry is stale.

The odometry of the first two tests comes from the test process (a robot that
stands still), so that the test decides when it stops.
"""

from __future__ import annotations

import math
import signal
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_helpers import (CONFIG, start_node, stop_all, TestGraph, wait_for,
                         wait_for_controller)
from smc_tracker import interface as ifc
from smc_tracker.wire import decode, encode
from std_msgs.msg import Float64MultiArray

pytestmark = pytest.mark.ros

CONTROLLER = 'smc_tracker.ros.controller_node'
REFERENCE = 'smc_tracker.ros.reference_node'
ROBOT = 'smc_tracker.ros.robot_node'


class _Timed(list):
    """A message list that also keeps the monotonic arrival time of each message."""

    def __init__(self) -> None:
        super().__init__()
        self.t: list[float] = []

    def append(self, m: Any) -> None:  # noqa: D102 (list.append)
        super().append(m)
        self.t.append(time.monotonic())


def _timed(g: TestGraph, topic: str, mtype: Any, qos: QoSProfile | None = None) -> _Timed:
    box = _Timed()
    g.messages[topic] = box
    g.subscriptions[topic] = g.node.create_subscription(
        mtype, topic, box.append, qos or QoSProfile(depth=1000))
    return box


class _FakeOdometry:
    """Odometry of a robot standing at the origin, published from the probe at 100 Hz."""

    def __init__(self, g: TestGraph, reliability: ReliabilityPolicy,
                 state: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)) -> None:
        self.g = g
        self.state = state
        self.pub = g.node.create_publisher(
            Odometry, 'odom', QoSProfile(depth=10, reliability=reliability))
        self.timer: Any = None
        self.sent = 0

    def start(self) -> None:
        self.timer = self.g.node.create_timer(0.01, self._send)

    def stop(self) -> None:
        if self.timer is not None:
            self.g.node.destroy_timer(self.timer)
            self.timer = None

    def _send(self) -> None:
        now = self.g.node.get_clock().now().nanoseconds
        self.pub.publish(encode.state_to_odom(self.state, now))
        self.sent += 1


def _status(m: Float64MultiArray) -> int:
    return int(decode.controller_state_from_msg(m)['status'])


def test_idle_is_silent_a_stop_is_sent_n_times_then_silence(ros_domain: int) -> None:
    repeats = 4
    ctl = {'odom_timeout': 0.3, 'stop_repeats': repeats}
    procs = [start_node(CONTROLLER, CONFIG, ros_domain, extra_params=ctl),
             start_node(REFERENCE, CONFIG, ros_domain)]
    try:
        with TestGraph(ros_domain) as g:
            states = _timed(g, 'controller_state', Float64MultiArray)
            cmds = _timed(g, 'wheel_torques', Float64MultiArray)
            assert wait_for_controller(g, 30.0)
            assert g.wait_for_publishers('wheel_torques', 1, 10.0)
            g.spin_for(5.0)                                   # no inputs: no command
            idle_cmds, idle_states = len(cmds), [_status(m) for m in states]
            odom = _FakeOdometry(g, ReliabilityPolicy.RELIABLE)
            odom.start()
            assert wait_for(lambda: sum(_status(m) == 0 for m in states) >= 100, 30.0,
                            g.spin_once)
            odom.stop()
            t_stop = time.monotonic()
            g.spin_for(2.5)                                   # stale: N stops, then silence
            after_stop = [m for m, t in zip(cmds, cmds.t) if t > t_stop]
            stale_states = [_status(m) for m, t in zip(states, states.t) if t > t_stop + 1.5]
            odom.start()                                      # back: tracking again
            n = len(cmds)
            assert wait_for(lambda: sum(not decode.command_brake(m) for m in cmds[n:]) >= 50, 30.0,
                            g.spin_once)
            odom.stop()
            procs[0].send_signal(signal.SIGINT)               # final stop, N times
            procs[0].wait(15)
            g.spin_for(0.5)
            final = cmds[-repeats - 1:]
    finally:
        outs = stop_all(procs)
    assert all(p.returncode == 0 for p in procs), outs
    assert idle_cmds == 0, f'{idle_cmds} commands from an idle controller in 5 s'
    assert idle_states and set(idle_states) == {ifc.STATUS_WAITING}, set(idle_states)
    # the commands still coming right after t_stop were computed before it (tracking ones)
    stops = [m for m in after_stop if decode.command_brake(m)]
    assert len(stops) == repeats, [decode.command_brake(m) for m in after_stop]
    assert all(list(m.data) == [0.0, 0.0] for m in stops)
    assert not [m for m in after_stop[after_stop.index(stops[0]):] if not decode.command_brake(m)]
    assert stale_states and set(stale_states) == {ifc.STATUS_ODOM_STALE}, set(stale_states)
    assert [decode.command_brake(m) for m in final] == [False] + [True] * repeats
    assert 'idle: no command on /wheel_torques' in outs[0]
    assert f'stop sent {repeats} times: no command on /wheel_torques' in outs[0]
    print(f'idle 5 s: {idle_cmds} commands; stale: {len(stops)} stops then silence; '
          f'shutdown: {len(final) - 1} final stops')


@pytest.mark.parametrize('override', [True, False])
def test_best_effort_odometry_needs_the_documented_override(ros_domain: int,
                                                            override: bool) -> None:
    ctl: dict[str, Any] = {'odom_timeout': 0.0}
    if override:
        ctl['qos_overrides./odom.subscription.reliability'] = 'best_effort'
    procs = [start_node(CONTROLLER, CONFIG, ros_domain, extra_params=ctl),
             start_node(REFERENCE, CONFIG, ros_domain, extra_params={'start_mode': 'immediate'})]
    try:
        with TestGraph(ros_domain) as g:
            states = _timed(g, 'controller_state', Float64MultiArray)
            assert wait_for_controller(g, 30.0)
            odom = _FakeOdometry(g, ReliabilityPolicy.BEST_EFFORT)
            odom.start()
            tracked = wait_for(lambda: sum(_status(m) == 0 for m in states) >= 50,
                               15.0 if override else 5.0, g.spin_once)
            odom.stop()
    finally:
        outs = stop_all(procs)
    assert all(p.returncode == 0 for p in procs), outs
    hint = 'qos_overrides./odom.subscription.reliability'
    if override:
        assert tracked, [_status(m) for m in states[-5:]]
        assert 'incompatible QoS' not in outs[0]
    else:
        assert not tracked
        assert 'incompatible QoS' in outs[0] and hint in outs[0], outs[0][-2000:]
        assert 'RELIABILITY' in outs[0]


@pytest.mark.parametrize('at_end', ['hold', 'stop'])
def test_at_end_stop_goes_silent_once_held_at_the_end(ros_domain: int, at_end: str) -> None:
    from smc_tracker.core.references import Circle
    end = Circle().sample(0.5)        # a 0.5 s trajectory; the robot stands at its end
    repeats = 2
    procs = [start_node(CONTROLLER, CONFIG, ros_domain,
                        extra_params={'at_end': at_end, 'stop_repeats': repeats,
                                      'odom_timeout': 0.0}),
             start_node(REFERENCE, CONFIG, ros_domain,
                        extra_params={'trajectory': 'circle', 'duration': 0.5})]
    try:
        with TestGraph(ros_domain) as g:
            states = _timed(g, 'controller_state', Float64MultiArray)
            cmds = _timed(g, 'wheel_torques', Float64MultiArray)
            assert wait_for_controller(g, 30.0)
            odom = _FakeOdometry(g, ReliabilityPolicy.RELIABLE, (end.x, end.y, end.theta,
                                                                 0.0, 0.0))
            odom.start()
            assert wait_for(lambda: sum(_status(m) == 0 for m in states) >= 250, 30.0,
                            g.spin_once)
            t_late = time.monotonic()
            g.spin_for(1.5)
            odom.stop()
    finally:
        outs = stop_all(procs)
    assert all(p.returncode == 0 for p in procs), outs
    rows = [decode.controller_state_from_msg(m) for m, t in zip(states, states.t) if t > t_late]
    assert rows and all(r['status'] == 0 and r['held'] == 1.0 for r in rows)
    late = [m for m, t in zip(cmds, cmds.t) if t > t_late]
    brakes = [decode.command_brake(m) for m in cmds]
    if at_end == 'hold':
        assert len(late) > 50 and not any(decode.command_brake(m) for m in late)
    else:
        assert not late, f'{len(late)} commands once stopped at the end'
        first = brakes.index(True)
        assert brakes[first:first + repeats + 1] == [True] * repeats, brakes[first - 2:]
        assert not any(brakes[first + repeats:]) and len(brakes) == first + repeats
        assert any(not b for b in brakes[:first])   # it tracked before the end


def _lv(level: Any) -> int:
    return int.from_bytes(level, 'little') if isinstance(level, bytes) else int(level)


def _level(s: DiagnosticStatus) -> int:
    return _lv(s.level)


OK, WARN, ERROR, STALE = (_lv(DiagnosticStatus.OK), _lv(DiagnosticStatus.WARN),
                          _lv(DiagnosticStatus.ERROR), _lv(DiagnosticStatus.STALE))


def test_diagnostics_change_level_when_the_odometry_goes_stale(ros_domain: int) -> None:
    circle = {'trajectory': 'circle'}
    on_circle = {'initial.x': 2.0, 'initial.theta': math.pi / 2}
    procs = [start_node(CONTROLLER, CONFIG, ros_domain, extra_params={'odom_timeout': 0.3}),
             start_node(REFERENCE, CONFIG, ros_domain, extra_params=circle)]
    try:
        with TestGraph(ros_domain) as g:
            diags = _timed(g, '/diagnostics', DiagnosticArray)
            states = _timed(g, 'controller_state', Float64MultiArray)
            assert wait_for_controller(g, 30.0)
            g.spin_for(1.5)                       # one diagnostics period without inputs
            t_robot = time.monotonic()
            robot = start_node(ROBOT, CONFIG, ros_domain, extra_params=on_circle)
            procs.append(robot)
            assert wait_for(lambda: sum(_status(m) == 0 for m in states) >= 300, 40.0,
                            g.spin_once)
            t_track = time.monotonic()
            g.spin_for(2.2)
            robot.send_signal(signal.SIGSTOP)
            t_stop = time.monotonic()
            g.spin_for(2.5)
            robot.send_signal(signal.SIGCONT)
            t_cont = time.monotonic()
            assert wait_for(lambda: bool(diags) and diags.t[-1] > t_cont + 2.2, 20.0,
                            g.spin_once)
    finally:
        outs = stop_all(procs)
    assert all(p.returncode == 0 for p in procs), outs

    def rows(who: str, t0: float, t1: float) -> list[DiagnosticStatus]:
        return [s for m, t in zip(diags, diags.t) if t0 < t < t1 for s in m.status
                if s.name.startswith(who)]
    ctl_idle = rows('/smc_controller', 0.0, t_robot)
    ctl_track = rows('/smc_controller', t_track + 1.1, t_stop)
    ctl_stale = rows('/smc_controller', t_stop + 1.1, t_cont)
    ctl_back = rows('/smc_controller', t_cont + 1.1, 1e18)
    robot_rows = rows('/sim_robot', t_track, t_stop)
    assert ctl_idle and ctl_track and ctl_stale and ctl_back and robot_rows
    assert _level(ctl_idle[-1]) == STALE, ctl_idle[-1].message
    assert all(_level(s) in (OK, WARN) for s in ctl_track), [s.message for s in ctl_track]
    assert all(_level(s) == ERROR and 'odom stale' in s.message
               for s in ctl_stale), [s.message for s in ctl_stale]
    assert _level(ctl_back[-1]) in (OK, WARN), ctl_back[-1].message
    keys = {kv.key for kv in ctl_track[-1].values}
    assert {'status', 'odom age', 'tracking error', 'saturation', 'rate'} <= keys, keys
    assert ctl_track[-1].hardware_id
    assert all(s.message.startswith('running') for s in robot_rows), [
        s.message for s in robot_rows]
    print('controller levels: tracking', {_level(s) for s in ctl_track}, 'stale',
          {_level(s) for s in ctl_stale}, '|', ctl_stale[-1].message)


@pytest.mark.parametrize('module', [CONTROLLER, ROBOT, REFERENCE])
def test_an_invalid_qos_override_stops_the_node_with_a_message(ros_domain: int,
                                                               module: str) -> None:
    topic = '/wheel_torques' if module == ROBOT else '/odom'
    proc = start_node(module, CONFIG, ros_domain,
                      extra_params={f'qos_overrides.{topic}.subscription.depth': 0})
    out = proc.communicate(timeout=60)[0]
    assert proc.returncode == 2, out[-2000:]
    assert 'invalid parameters' in out and 'depth must be >= 1' in out and topic in out
    assert 'Traceback' not in out
