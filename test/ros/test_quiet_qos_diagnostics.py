"""
Issue 12 on the real nodes over DDS: a quiet idle controller, QoS overrides, /diagnostics.

- idle: 0 messages on the command topic during 2 s without inputs; after the
  odometry goes stale exactly ``stop_repeats`` zero commands, then silence;
  tracking again when it comes back, and ``stop_repeats`` final stops on SIGINT;
- a robot publishing best-effort odometry is tracked once
  ``qos_overrides./odom.subscription.reliability: best_effort`` is set; without
  it the controller's log says why nothing arrives;
- ``/diagnostics`` from the controller and the robot, whose level goes to ERROR
  while the odometry is stale; the ladder's timing (OK, WARN while late, ERROR
  from ``odom_timeout`` on, never before) in-process on an injected clock.

The odometry of the first two tests comes from the test process (a robot that
stands still), so that the test decides when it stops. Every check is a count,
an order or a one-sided bound: each phase ends once what it waits for was heard
(a time-out only detects a hang); a silence is checked over a window, which a
slow machine can only make shorter in periods, never louder.
"""

from __future__ import annotations

import math
import signal
import time
from typing import Any, Callable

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
HANG = 60.0   # [s] a wait longer than this is a hang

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


@pytest.mark.load_tolerant   # counts, order, one-sided bounds
def test_idle_is_silent_a_stop_is_sent_n_times_then_silence(ros_domain: int) -> None:
    repeats = 4
    ctl = {'odom_timeout': 0.3, 'stop_repeats': repeats}
    procs = [start_node(CONTROLLER, CONFIG, ros_domain, extra_params=ctl),
             start_node(REFERENCE, CONFIG, ros_domain)]
    try:
        with TestGraph(ros_domain) as g:
            states = _timed(g, 'controller_state', Float64MultiArray)
            cmds = _timed(g, 'wheel_torques', Float64MultiArray)
            assert wait_for_controller(g, HANG)
            assert g.wait_for_publishers('wheel_torques', 1, HANG)
            g.spin_for(2.0)                                   # no inputs: no command
            idle_cmds, idle_states = len(cmds), [_status(m) for m in states]
            odom = _FakeOdometry(g, ReliabilityPolicy.RELIABLE)
            odom.start()
            assert wait_for(lambda: sum(_status(m) == 0 for m in states) >= 100, HANG,
                            g.spin_once)
            odom.stop()
            t_stop = time.monotonic()
            n_states = len(states)

            def stale_heard() -> bool:   # N stops, and stale rows after the first stale one
                st = [_status(m) for m in states[n_states:]]
                first = st.index(ifc.STATUS_ODOM_STALE) if ifc.STATUS_ODOM_STALE in st else None
                return (sum(decode.command_brake(m) for m in cmds) >= repeats
                        and first is not None and len(st) - first >= 20)
            assert wait_for(stale_heard, HANG, g.spin_once)
            g.spin_for(0.5)                                   # ... then silence
            after_stop = [m for m, t in zip(cmds, cmds.t) if t > t_stop]
            st = [_status(m) for m in states[n_states:]]
            stale_states = st[st.index(ifc.STATUS_ODOM_STALE):]
            odom.start()                                      # back: tracking again
            n = len(cmds)
            assert wait_for(lambda: sum(not decode.command_brake(m) for m in cmds[n:]) >= 50,
                            HANG, g.spin_once)
            odom.stop()
            n = len(cmds)
            procs[0].send_signal(signal.SIGINT)               # final stop, N times
            procs[0].wait(HANG)
            assert wait_for(lambda: sum(decode.command_brake(m) for m in cmds[n:]) >= repeats,
                            HANG, g.spin_once)
            g.spin_for(0.2)
            final = cmds[-repeats - 1:]
    finally:
        outs = stop_all(procs)
    assert all(p.returncode == 0 for p in procs), outs
    assert idle_cmds == 0, f'{idle_cmds} commands from an idle controller in 2 s'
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
    print(f'idle 2 s: {idle_cmds} commands; stale: {len(stops)} stops then silence; '
          f'shutdown: {len(final) - 1} final stops')


@pytest.mark.load_tolerant   # counts, order, one-sided bounds
@pytest.mark.parametrize('override', [True, False])
def test_best_effort_odometry_needs_the_documented_override(ros_domain: int, tmp_path: Any,
                                                            override: bool) -> None:
    ctl: dict[str, Any] = {'odom_timeout': 0.0}
    if override:
        ctl['qos_overrides./odom.subscription.reliability'] = 'best_effort'
    log = tmp_path / 'controller.log'
    procs = [start_node(CONTROLLER, CONFIG, ros_domain, extra_params=ctl, log_path=log),
             start_node(REFERENCE, CONFIG, ros_domain, extra_params={'start_mode': 'immediate'})]
    try:
        with TestGraph(ros_domain) as g:
            states = _timed(g, 'controller_state', Float64MultiArray)
            assert wait_for_controller(g, HANG)
            odom = _FakeOdometry(g, ReliabilityPolicy.BEST_EFFORT)
            odom.start()
            if override:
                tracked = wait_for(lambda: sum(_status(m) == 0 for m in states) >= 50, HANG,
                                   g.spin_once)
            else:   # until the controller said why (the match refused), then a while more
                assert wait_for(lambda: 'incompatible QoS' in log.read_text(), HANG,
                                g.spin_once)
                tracked = wait_for(lambda: sum(_status(m) == 0 for m in states) >= 50, 1.0,
                                   g.spin_once)
            odom.stop()
    finally:
        outs = stop_all(procs)
    outs[0] = log.read_text()
    assert all(p.returncode == 0 for p in procs), outs
    hint = 'qos_overrides./odom.subscription.reliability'
    if override:
        assert tracked, [_status(m) for m in states[-5:]]
        assert 'incompatible QoS' not in outs[0]
    else:
        assert not tracked
        assert 'incompatible QoS' in outs[0] and hint in outs[0], outs[0][-2000:]
        assert 'RELIABILITY' in outs[0]


@pytest.mark.load_tolerant   # counts, order, one-sided bounds
@pytest.mark.parametrize('at_end', ['hold', 'stop'])
def test_at_end_stop_goes_silent_once_held_at_the_end(ros_domain: int, at_end: str) -> None:
    from smc_tracker.core.references import Circle
    duration = 1.5   # [s] of trajectory; the robot stands at its end
    end = Circle().sample(duration)
    repeats = 2
    procs = [start_node(CONTROLLER, CONFIG, ros_domain,
                        extra_params={'at_end': at_end, 'stop_repeats': repeats,
                                      'odom_timeout': 0.0}),
             start_node(REFERENCE, CONFIG, ros_domain,
                        extra_params={'trajectory': 'circle', 'duration': duration})]
    try:
        with TestGraph(ros_domain) as g:
            states = _timed(g, 'controller_state', Float64MultiArray)
            cmds = _timed(g, 'wheel_torques', Float64MultiArray)
            assert wait_for_controller(g, HANG)
            # the controller is silent until it tracks: its command writer matched from the
            # reader's side before the odometry starts (the stops come `duration` later)
            assert wait_for(lambda: g.subscriptions['wheel_torques'].get_publisher_count() > 0,
                            HANG, g.spin_once)
            odom = _FakeOdometry(g, ReliabilityPolicy.RELIABLE, (end.x, end.y, end.theta,
                                                                 0.0, 0.0))
            odom.start()
            assert wait_for(lambda: sum(_status(m) == 0 for m in states) >= 250, HANG,
                            g.spin_once)
            t_late = time.monotonic()
            n = len(states)
            if at_end == 'hold':   # holding: a command per period goes on
                n_cmds = len(cmds)
                assert wait_for(lambda: len(cmds) > n_cmds + 50, HANG, g.spin_once)
            else:                  # stopped: a window of 50 more rows without a command
                assert wait_for(lambda: len(states) > n + 50, HANG, g.spin_once)
            odom.stop()
    finally:
        outs = stop_all(procs)
    assert all(p.returncode == 0 for p in procs), outs
    rows = [decode.controller_state_from_msg(m) for m, t in zip(states, states.t) if t > t_late]
    assert rows and all(r['status'] == 0 and r['held'] == 1.0 for r in rows)
    late = [m for m, t in zip(cmds, cmds.t) if t > t_late]
    brakes = [decode.command_brake(m) for m in cmds]
    if at_end == 'hold':
        assert not any(decode.command_brake(m) for m in late)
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


@pytest.mark.load_tolerant   # in-process: an injected clock, no DDS
@pytest.mark.parametrize('timeout', [0.3, 1.0])
def test_a_stopped_odometry_is_late_then_stale_at_odom_timeout_never_error_before(
        timeout: float) -> None:
    """The controller's ladder (ros/controller_health.py) on an injected clock: OK, WARN, ERROR."""
    from smc_tracker.ros.diagnostics import DiagnosticLimits, loop_status, RateMeter
    lim = DiagnosticLimits(input_warn_age=min(0.1, timeout), input_error_age=timeout)
    meter = RateMeter(1.0)
    last = 0.0
    for k in range(300):                     # 3 s of tracking steps at 100 Hz
        last = k * 0.01
        meter.tick(last)
    ladder = []
    for i in range(1, 200):                  # then no odometry: ages 0.01 .. 1.99 s
        age = i * 0.01
        st = loop_status('n', 'hw', 'tracking', {'odom': age}, rate=meter.rate(last + age),
                         nominal_rate=100.0, limits=lim)
        ladder.append((age, _level(st), st.message))
    assert all(lv == OK for a, lv, _ in ladder if a < lim.input_warn_age - 1e-9), ladder
    late = [(a, lv, m) for a, lv, m in ladder if lim.input_warn_age + 1e-9 < a < timeout - 1e-9]
    assert late and all(lv == WARN and 'odom late' in m for a, lv, m in late), late
    stale = [(a, lv, m) for a, lv, m in ladder if a >= timeout + 1e-9]
    assert stale and all(lv == ERROR and 'odom stale' in m for a, lv, m in stale), stale
    # a loop slow with its input on time is still an ERROR (the gap is not a pass)
    slow = RateMeter(1.0)
    for k in range(40):                      # 13 Hz for 3 s
        slow.tick(k / 13.0)
    for age in (0.0, 0.05, 0.07):
        st = loop_status('n', 'hw', 'tracking', {'odom': age}, rate=slow.rate(39 / 13.0 + age),
                         nominal_rate=100.0, limits=lim)
        assert _level(st) == ERROR and 'rate' in st.message, st.message


def _stale(s: DiagnosticStatus) -> bool:
    """Say whether a controller row reports the odometry stale (ERROR, its reason)."""
    return 'odom stale' in s.message


@pytest.mark.load_tolerant   # reasons, order, counts (the ladder's timing: the test above)
def test_diagnostics_change_level_when_the_odometry_goes_stale(ros_domain: int) -> None:
    """
    Over DDS: idle STALE, tracking, then ERROR 'odom stale' while the robot is stopped, back.

    Judged by the reasons a row gives, in the order heard: a loaded machine may
    lower the rate held while tracking (a rate WARN or ERROR is a true report of
    it), never make the odometry stale before the pause nor fresh inside it.
    """
    circle = {'trajectory': 'circle'}
    on_circle = {'initial.x': 2.0, 'initial.theta': math.pi / 2}
    # odom_timeout 1 s: a gap of a loaded machine is not a stale period; the pause is
    procs = [start_node(CONTROLLER, CONFIG, ros_domain, extra_params={'odom_timeout': 1.0}),
             start_node(REFERENCE, CONFIG, ros_domain, extra_params=circle)]

    def rows(who: str, t0: float, t1: float = 1e18) -> list[DiagnosticStatus]:
        return [s for m, t in zip(diags, diags.t) if t0 < t < t1 for s in m.status
                if s.name.startswith(who)]

    def heard(who: str, t0: float, n: int,
              which: Callable[[DiagnosticStatus], bool] = lambda s: True) -> Callable[[], bool]:
        return lambda: sum(map(which, rows(who, t0))) >= n
    try:
        with TestGraph(ros_domain) as g:
            diags = _timed(g, '/diagnostics', DiagnosticArray)
            states = _timed(g, 'controller_state', Float64MultiArray)
            assert wait_for_controller(g, HANG)
            # diagnostics without inputs
            assert wait_for(heard('/smc_controller', 0.0, 1), HANG, g.spin_once)
            t_robot = time.monotonic()
            robot = start_node(ROBOT, CONFIG, ros_domain, extra_params=on_circle)
            procs.append(robot)
            assert wait_for(lambda: sum(_status(m) == 0 for m in states) >= 300, HANG,
                            g.spin_once)
            t_track = time.monotonic()   # two diagnostics while tracking, the robot's too
            assert wait_for(lambda: heard('/smc_controller', t_track, 2)()
                            and heard('/sim_robot', t_track, 1)(), HANG, g.spin_once)
            robot.send_signal(signal.SIGSTOP)
            t_stop = time.monotonic()    # stale: until two stale rows were heard
            assert wait_for(heard('/smc_controller', t_stop, 2, _stale), HANG, g.spin_once)
            robot.send_signal(signal.SIGCONT)
            t_cont = time.monotonic()    # back: until a tracking row
            assert wait_for(heard('/smc_controller', t_cont, 1,
                                  lambda s: s.message.startswith('tracking')), HANG,
                            g.spin_once)
    finally:
        outs = stop_all(procs)
    assert all(p.returncode == 0 for p in procs), outs
    ctl_idle = rows('/smc_controller', 0.0, t_robot)
    ctl_track = rows('/smc_controller', t_track, t_stop)
    after_stop = rows('/smc_controller', t_stop, t_cont)
    first = next(i for i, s in enumerate(after_stop) if _stale(s))
    ctl_stale = after_stop[first:]   # in order: once stale, stale until the robot is back
    ctl_back = rows('/smc_controller', t_cont)
    robot_rows = rows('/sim_robot', t_track, t_stop)
    assert ctl_idle and ctl_track and ctl_stale and ctl_back and robot_rows
    assert _level(ctl_idle[-1]) == STALE and 'no odom' in ctl_idle[-1].message, (
        ctl_idle[-1].message)
    # tracking: no input stale nor missing (the rows before the pause)
    assert all(s.message.startswith('tracking') and _level(s) != STALE and 'stale' not in
               s.message for s in ctl_track), [s.message for s in ctl_track]
    # the ladder's order: no row before the first stale one says stale; from it on,
    # ERROR 'odom stale' until the robot is back
    assert not any(_stale(s) for s in ctl_track + after_stop[:first])
    assert all(_level(s) == ERROR and _stale(s) and s.message.startswith('odometry stale')
               for s in ctl_stale), [s.message for s in ctl_stale]   # the status, the age
    assert any(s.message.startswith('tracking') for s in ctl_back), [
        s.message for s in ctl_back]
    keys = {kv.key for kv in ctl_track[-1].values}
    assert {'status', 'odom age', 'tracking error', 'saturation', 'rate'} <= keys, keys
    assert ctl_track[-1].hardware_id
    assert all(s.message.startswith('running') for s in robot_rows), [
        s.message for s in robot_rows]
    print('controller levels: tracking', {_level(s) for s in ctl_track}, 'stale',
          {_level(s) for s in ctl_stale}, '|', ctl_stale[-1].message)


@pytest.mark.load_tolerant   # counts, order, one-sided bounds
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


@pytest.mark.load_tolerant   # in-process: injected stamps and clock, no DDS
def test_a_robot_not_following_its_cmd_vel_is_a_warn_on_diagnostics() -> None:
    """The health of a real ControllerLoop whose robot is blocked, then freed."""
    from types import SimpleNamespace

    from smc_tracker.core.references import Circle
    from smc_tracker.core.trajectory import from_reference
    from smc_tracker.params import controller_params_from, defaults
    from smc_tracker.ros.controller_health import ControllerHealth
    from smc_tracker.ros.controller_loop import ControllerLoop, LoopConfig
    ns, period = 1_000_000_000, 10_000_000   # [ns] odometry every 10 ms
    loop = ControllerLoop(controller_params_from(defaults('smc_controller')).with_(dt=0.01),
                          LoopConfig(dt=0.01, cmd_vel_mode=True))
    loop.on_trajectory(0, 'odom', from_reference(Circle(duration=60.0), 60.0, 0.05))
    health = ControllerHealth()
    node = SimpleNamespace(
        loop=loop, gate=SimpleNamespace(tracking_since_stop=True, sent=0),
        progress=SimpleNamespace(failed=False), goal=SimpleNamespace(reached=False),
        feedback=None, get_fully_qualified_name=lambda: '/smc_controller',
        get_namespace=lambda: '/')
    s = [2.0, 0.0, math.pi / 2, 0.0, 0.0]   # on the circle's start, then blocked: v = w = 0

    def levels(k0: int, n: int, blocked: bool) -> list[tuple[int, str]]:
        out = []
        for k in range(k0, k0 + n):
            now = 1_700_000_000 * ns + k * period
            loop.on_odometry(now, tuple(s), 'odom', now / ns, now)
            step = loop.tick(now, now / ns)
            if not blocked:   # the ideal robot does what it is told over one period
                th = s[2]
                s[:] = [s[0] + step.v * 0.01 * math.cos(th), s[1] + step.v * 0.01 * math.sin(th),
                        th + step.w * 0.01, step.v, step.w]
            assert step.cmd is not None
            health.note(step.cmd, now / ns)
            st = health.status(node, now / ns)
            out.append((_level(st), st.message))
        return out
    tracking = levels(0, 100, blocked=False)
    blocked = levels(100, 200, blocked=True)
    assert not any('not following' in m for _, m in tracking), tracking[-1]
    warned = [(lv, m) for lv, m in blocked if 'robot not following' in m]
    assert warned and all(lv == WARN for lv, _ in warned), blocked[-1]
    assert blocked[-1] == warned[-1]   # once reported, it stays until the robot follows again
