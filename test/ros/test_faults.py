"""
Faults tried on the real nodes over DDS (claimed domain ids; docs/faults.md lists them).

Each test runs the nodes as separate processes and watches everything they
publish from a probe node in the test process.
"""

from __future__ import annotations

import math
from pathlib import Path
import signal
import time
from typing import Any, Iterator

from hypothesis import given, HealthCheck, settings, strategies as st
from nav_msgs.msg import Odometry, Path as PathMsg
import pytest
from rclpy.parameter import Parameter
from ros_helpers import (claim_domain, CONFIG, start_node, stop_all, TestGraph,
                         wait_for, wait_for_controller)
from smc_tracker import interface as ifc
from smc_tracker.core.references import Reference
from smc_tracker.wire import decode, encode
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

pytestmark = pytest.mark.ros  # every test here talks over rclpy/DDS
HANG = 60.0  # [s] a wait longer than this is a hang

ROBOT = 'smc_tracker.ros.robot_node'
CONTROLLER = 'smc_tracker.ros.controller_node'
REFERENCE = 'smc_tracker.ros.reference_node'
DT = 0.01  # [s] control period of the shipped config


def _state(m: Float64MultiArray) -> dict[str, float]:
    return decode.controller_state_from_msg(m)


class _Stamped(list):
    """A message list that also keeps the monotonic arrival time of each message."""

    def __init__(self) -> None:
        super().__init__()
        self.t: list[float] = []

    def append(self, m: Any) -> None:  # noqa: D102 (list.append)
        super().append(m)
        self.t.append(time.monotonic())


def _subscribe_timed(g: TestGraph, topic: str, mtype: Any) -> _Stamped:
    from rclpy.qos import QoSProfile
    box = _Stamped()
    g.messages[topic] = box
    g.subscriptions[topic] = g.node.create_subscription(mtype, topic, box.append,
                                                        QoSProfile(depth=1000))
    return box


@pytest.mark.load_tolerant   # stamps of the nodes' clocks: one-sided causal bounds, counts
def test_odometry_stopped_commands_a_stop_then_tracking_resumes(ros_domain: int) -> None:
    timeout = 0.3  # [s] odom_timeout
    ctl = {'odom_timeout': timeout}   # wall time: the robot's SIGSTOP does not stop the clock
    procs = [start_node(CONTROLLER, CONFIG, ros_domain, extra_params=ctl),
             start_node(REFERENCE, CONFIG, ros_domain)]
    try:
        with TestGraph(ros_domain) as g:
            states = _subscribe_timed(g, 'controller_state', Float64MultiArray)
            cmds = _subscribe_timed(g, 'wheel_torques', Float64MultiArray)
            odom = _subscribe_timed(g, 'odom', Odometry)
            assert wait_for_controller(g, 30.0)
            robot = start_node(ROBOT, CONFIG, ros_domain)
            procs.append(robot)
            # the probe must hear the odometry itself (its own discovery of the robot can lag
            # the controller's) before the publisher is frozen
            assert wait_for(lambda: sum(_state(m)['status'] == 0 for m in states) >= 200
                            and len(odom) >= 100, HANG, g.spin_once)
            robot.send_signal(signal.SIGSTOP)       # the odometry publisher stops
            t_stop_sys = time.time()                # [s] system time, as the nodes' clocks
            g.spin_for(1.5)
            robot.send_signal(signal.SIGCONT)       # ... and comes back
            t_cont = time.monotonic()
            t_cont_sys = time.time()
            assert wait_for(lambda: sum(_state(m)['status'] == 0 and t > t_cont
                                        for m, t in zip(states, states.t)) >= 100, HANG,
                            g.spin_once)
    finally:
        outs = stop_all(procs)
    assert all(p.returncode == 0 for p in procs), ([p.returncode for p in procs], outs)
    # Judged on the nodes' own clocks (system time, no use_sim_time here), not on arrival at
    # the probe, whose single-threaded executor may work through a backlog late under load:
    # the last odometry published before the pause, and the controller's first stale period.
    # (only what arrived before SIGCONT: on resuming, the real-time robot publishes the
    # steps it missed, stamped inside the pause)
    stamps = sorted(decode.time_to_ns(o.header.stamp) * 1e-9 for o, t in zip(odom, odom.t)
                    if t < t_cont)
    last_odom = max(t for t in stamps if t <= t_stop_sys + 0.05)
    assert not [t for t in stamps if t_stop_sys + 0.1 < t < t_cont_sys], 'odometry in the pause'
    # (a loaded machine may add a stale period of its own before the pause, or a stale
    # reference in it: only the odometry's stale rows after the last odometry are judged)
    rows = [_state(m) for m in states]
    stale = [r for r in rows if last_odom < r['t'] < t_cont_sys
             and r['status'] == ifc.STATUS_ODOM_STALE]
    assert stale, 'no stale period reported while the odometry was stopped'
    delay = stale[0]['t'] - last_odom
    # causal: the controller received the last odometry after its stamp and judges its age
    # from the receipt, so not before the timeout (how late after it is a measurement:
    # bench/bench_realtime_figures.py, watchdog; the boundary itself: test_watchdog_loop.py)
    assert delay >= timeout - 0.1, delay
    assert all(r['brake'] == 1.0 for r in stale)
    stops = [m for m in cmds if decode.command_brake(m)]
    assert stops, 'no stop command while the odometry was stopped'
    assert all(m.data[0] == 0.0 and m.data[1] == 0.0 for m in stops)
    # resumed: tracking again (the wait above: 100 tracking rows after SIGCONT). The error
    # it resumes from is not judged: after the gap the trajectory is re-timed (the reference
    # waits where the robot was: test/unit/ros/test_input_guards.py), and how far the robot
    # had converged before the pause depends on when the 200 rows were heard.
    after = [_state(m) for m, t in zip(states, states.t)
             if t > t_cont and _state(m)['status'] == 0]
    assert all(math.isfinite(s['xe']) and math.isfinite(s['ye']) for s in after)
    err = max(math.hypot(s['xe'], s['ye']) for s in after[:50])
    print(f'stop {delay * 1e3:.0f} ms after the last odometry (timeout {timeout * 1e3:.0f} ms); '
          f'error {err:.2f} m after the resume; re-timed: {"re-timed by" in outs[0]}')


@pytest.mark.load_tolerant   # the robot's sim-time stamps: one-sided causal bounds
def test_controller_killed_robot_stops_within_its_command_timeout(ros_domain: int) -> None:
    timeout = 0.3  # [s] sim_robot command_timeout (sim time: the robot owns /clock)
    sim = {'use_sim_time': True}
    procs = [start_node(CONTROLLER, CONFIG, ros_domain, extra_params=sim),
             start_node(REFERENCE, CONFIG, ros_domain, extra_params=sim)]
    try:
        with TestGraph(ros_domain) as g:
            states = g.subscribe('controller_state', Float64MultiArray)
            cmds = g.subscribe('wheel_torques', Float64MultiArray)
            odom = g.subscribe('odom', Odometry)
            assert wait_for_controller(g, 30.0)
            procs.append(start_node(ROBOT, CONFIG, ros_domain,
                                    extra_params={**sim, 'publish_clock': True,
                                                  'command_timeout': timeout}))
            assert wait_for(lambda: sum(_state(m)['status'] == 0 for m in states) >= 200, HANG,
                            g.spin_once)
            # kill it while it tracks and the robot moves (not in a stop it commanded itself)
            # (the probe's own reader of the odometry may match the robot later than the
            # controller's did: wait until it hears it too)
            assert wait_for(lambda: bool(odom) and _state(states[-1])['status'] == 0
                            and abs(odom[-1].twist.twist.linear.x) > 1.0, HANG, g.spin_once), (
                [_state(m)['status'] for m in states[-20:]], len(odom))
            procs[0].kill()                              # SIGKILL: no final stop
            procs[0].wait(10)

            def past_the_stop() -> bool:
                # odometry stamped 2 s (sim) past the last command heard: the probe, maybe
                # behind under load, holds the whole braking and the rest after it
                stamps = [decode.command_stamp(m) for m in cmds if not decode.command_brake(m)]
                last = max((x for x in stamps if x is not None), default=None)
                return bool(odom) and last is not None and (
                    decode.time_to_ns(odom[-1].header.stamp) > last + ifc.sec_to_ns(2.0))
            assert wait_for(past_the_stop, HANG, g.spin_once)
    finally:
        outs = stop_all(procs)
    assert procs[0].returncode == -signal.SIGKILL
    assert all(p.returncode == 0 for p in procs[1:]), outs
    last_cmd = max(decode.command_stamp(m) for m in cmds if not decode.command_brake(m))
    after = [(decode.time_to_ns(o.header.stamp), o.twist.twist.linear.x,
              o.twist.twist.angular.z, o.pose.pose.position.x)
             for o in odom if decode.time_to_ns(o.header.stamp) > last_cmd]
    v0 = max(abs(a[1]) for a in after[:5])
    assert v0 > 0.5, after[:5]                          # it was moving when the controller died
    # one-sided on the robot's clock: it moves on the last command until the timeout has
    # passed since that command's stamp (its receipt, which counts, comes later), then
    # brakes to rest and stays. (The upper bound, braking within the timeout of the
    # receipt at the deceleration limits: test/unit/ros/test_robot_loop.py.)
    early = [a for a in after if a[0] < last_cmd + ifc.sec_to_ns(timeout) - ifc.sec_to_ns(DT)]
    assert early and all(a[1] != 0.0 or a[2] != 0.0 for a in early), early[-3:]
    moving_until = max(a[0] for a in after if a[1] != 0.0 or a[2] != 0.0)
    resting = [a for a in after if a[0] > moving_until]
    assert resting and all(a[1] == 0.0 and a[2] == 0.0 for a in resting)
    assert len({a[3] for a in resting}) == 1            # it does not move any more
    print(f'robot at rest {(moving_until - last_cmd) * 1e-9:.3f} s after the last command '
          f'(timeout {timeout} s, v0 {v0:.2f} m/s)')


# fuzzing ---------------------------------------------------------------------------------
_WILD = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64),
                  st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e12, 0.0, 1.0]))


@st.composite
def _odom_msgs(draw: Any) -> Odometry:
    m = Odometry()
    m.header.stamp.sec = draw(st.integers(-5, 2 ** 31 - 1))
    m.header.stamp.nanosec = draw(st.integers(0, 999_999_999))
    p, q, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
    p.x, p.y = draw(_WILD), draw(_WILD)
    zero_q = draw(st.booleans())
    q.x, q.y, q.z, q.w = (0.0, 0.0, 0.0, 0.0) if zero_q else (0.0, 0.0, draw(_WILD), 1.0)
    tw.linear.x, tw.angular.z = draw(_WILD), draw(_WILD)
    return m


@st.composite
def _reference_msgs(draw: Any) -> MultiDOFJointTrajectory:
    ref = Reference(0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    m = encode.reference_to_msg(ref, 0, 0)
    m.header.stamp.sec = draw(st.integers(0, 2 ** 31 - 1))
    tf = m.points[0].transforms[0]
    tf.translation.x, tf.translation.y = draw(_WILD), draw(_WILD)
    tf.rotation.w = draw(st.sampled_from([0.0, 1.0, math.nan, 2.0]))
    m.points[0].velocities[0].linear.x = draw(_WILD)
    m.points[0].accelerations[0].angular.z = draw(_WILD)
    return m


@st.composite
def _torque_msgs(draw: Any) -> Float64MultiArray:
    m = Float64MultiArray()
    m.data = [draw(_WILD), draw(_WILD)]
    return m


@pytest.fixture(scope='module')
def fuzz_graph() -> Iterator[dict[str, Any]]:
    """Run controller, reference publisher and robot on one domain, and a probe that hears all."""
    with claim_domain() as d:
        procs = [start_node(CONTROLLER, CONFIG, d), start_node(REFERENCE, CONFIG, d),
                 start_node(ROBOT, CONFIG, d)]
        g = TestGraph(d)
        try:
            heard = {t: g.subscribe(t, mt) for t, mt in (
                ('odom', Odometry), ('controller_state', Float64MultiArray),
                ('wheel_torques', Float64MultiArray), ('reference', MultiDOFJointTrajectory),
                ('reference_path', PathMsg))}
            pubs = {'odom': g.node.create_publisher(Odometry, 'odom', 10),
                    'reference': g.node.create_publisher(MultiDOFJointTrajectory, 'reference', 10),
                    'wheel_torques': g.node.create_publisher(Float64MultiArray, 'wheel_torques',
                                                             10)}
            assert wait_for(lambda: all(p.get_subscription_count() >= 1 for p in pubs.values())
                            and len(heard['controller_state']) > 0, HANG, g.spin_once)
            yield {'g': g, 'procs': procs, 'heard': heard, 'pubs': pubs, 'sent': [0]}
        finally:
            g.close()
            outs = stop_all(procs)
            assert all(p.returncode == 0 for p in procs), ([p.returncode for p in procs], outs)


def _finite_values(m: Any) -> list[float]:
    if isinstance(m, Odometry):
        p, q, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
        return [p.x, p.y, p.z, q.x, q.y, q.z, q.w, tw.linear.x, tw.angular.z,
                *m.pose.covariance, *m.twist.covariance]
    if isinstance(m, Float64MultiArray):
        return list(m.data)
    if isinstance(m, MultiDOFJointTrajectory):
        pt = m.points[0]
        tf = pt.transforms[0]
        return [tf.translation.x, tf.translation.y, tf.rotation.z, tf.rotation.w,
                pt.velocities[0].linear.x, pt.velocities[0].angular.z,
                pt.accelerations[0].linear.x, pt.accelerations[0].angular.z]
    if isinstance(m, PathMsg):
        return [c for ps in m.poses for c in (ps.pose.position.x, ps.pose.position.y,
                                              ps.pose.orientation.z, ps.pose.orientation.w)]
    return []


@pytest.mark.load_tolerant   # counts, messages, exit codes
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.one_of(st.tuples(st.just('odom'), _odom_msgs()),
                          st.tuples(st.just('reference'), _reference_msgs()),
                          st.tuples(st.just('wheel_torques'), _torque_msgs())),
                min_size=1, max_size=12))
def test_fuzzed_messages_never_crash_a_node_nor_leave_it_non_finite(
        fuzz_graph: dict[str, Any], batch: list[tuple[str, Any]]) -> None:
    g, heard = fuzz_graph['g'], fuzz_graph['heard']
    for topic, msg in batch:
        fuzz_graph['pubs'][topic].publish(msg)
    fuzz_graph['sent'][0] += len(batch)
    g.spin_for(0.05)
    assert all(p.poll() is None for p in fuzz_graph['procs'])   # nobody crashed
    for topic, box in heard.items():
        mine = topic in fuzz_graph['pubs']
        for m in box:
            vals = _finite_values(m)
            if mine and not all(math.isfinite(v) for v in vals):
                continue   # one of the probe's own fuzzed messages, heard back
            assert all(math.isfinite(v) for v in vals), (topic, m)
    rejected = [_state(m)['rejected'] for m in heard['controller_state']]
    assert rejected == sorted(rejected)


@pytest.mark.load_tolerant   # counts, messages, exit codes
def test_fuzz_summary_the_controller_counted_rejections(fuzz_graph: dict[str, Any]) -> None:
    g, heard = fuzz_graph['g'], fuzz_graph['heard']
    bad = Odometry()   # zero quaternion: always rejected

    def counted() -> float:
        return max((_state(m)['rejected'] for m in heard['controller_state']), default=0.0)
    # one at a time, each until counted: beside the robot's 100 Hz odometry a controller
    # starved of CPU can lose one from its reader's history of 10 before taking it
    end = time.monotonic() + HANG
    for _ in range(5):
        before = counted()
        while counted() < before + 1 and time.monotonic() < end:
            fuzz_graph['pubs']['odom'].publish(bad)
            wait_for(lambda: counted() >= before + 1, 1.0, g.spin_once)
        assert counted() >= before + 1, 'a rejected odometry was not counted'
    assert all(p.poll() is None for p in fuzz_graph['procs'])
    states = [_state(m) for m in heard['controller_state']]
    assert any(s['status'] == ifc.STATUS_INPUT_REJECTED for s in states)
    n_own = sum(m.header.frame_id == '' for m in heard['odom'])
    print(f'{fuzz_graph["sent"][0] + 5} fuzzed messages sent, {int(states[-1]["rejected"])} '
          f'rejected by the controller, {len(heard["odom"]) - n_own} robot odometry and '
          f'{len(heard["wheel_torques"])} commands heard, all finite')


# shutdown --------------------------------------------------------------------------------
@pytest.mark.load_tolerant   # counts, messages, exit codes
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_an_idle_controller_quietly(ros_domain: int, sig: int) -> None:
    """A controller that never tracked exits 0 with no command and no warning."""
    proc = start_node(CONTROLLER, CONFIG, ros_domain)
    try:
        with TestGraph(ros_domain) as g:
            g.subscribe('controller_state', Float64MultiArray)
            cmds = g.subscribe('wheel_torques', Float64MultiArray)
            assert wait_for_controller(g, 30.0)
            g.spin_for(0.5)   # idle: no command, but the writer has matched
            proc.send_signal(sig)
            proc.wait(15)
            g.spin_for(0.3)
    finally:
        out = stop_all([proc])[0]
    assert proc.returncode == 0, out
    assert cmds == []
    assert 'final stop' not in out and 'WARN' not in out, out


# parameters ------------------------------------------------------------------------------
INVALID = [   # (node, parameter, value, words the message must hold)
    (CONTROLLER, 'p', 1.0, "'p' = 1.0"),
    (CONTROLLER, 'p', 0.0, '(0.0, 1.0)'),
    (CONTROLLER, 'k1', -1.0, "'k1' = -1.0"),
    (CONTROLLER, 'l2', -0.5, "'l2' = -0.5"),
    (CONTROLLER, 'law', 'bogus', "'law' = 'bogus'"),
    (CONTROLLER, 'controller', 'pid', "'controller' = 'pid'"),
    (CONTROLLER, 'limits.v_max', -1.0, "'limits.v_max' = -1.0"),
    (CONTROLLER, 'limits.tau_max', -10.0, "'limits.tau_max' = -10.0"),
    (CONTROLLER, 'odom_timeout', -0.1, "'odom_timeout' = -0.1"),
    (CONTROLLER, 'reference_timeout', -1.0, "'reference_timeout' = -1.0"),
    (CONTROLLER, 'robot.mass', 0.0, "'robot.mass' = 0.0"),
    (ROBOT, 'command_timeout', -1.0, "'command_timeout' = -1.0"),
    (REFERENCE, 'dt', 0.0, "'dt' = 0.0"),
]


@pytest.mark.load_tolerant   # counts, messages, exit codes
def test_invalid_parameters_are_refused_at_start_up(tmp_path: Path, ros_domain: int) -> None:
    unknown = tmp_path / 'unknown.yaml'
    unknown.write_text(CONFIG.read_text().replace(
        'smc_controller:\n  ros__parameters:\n',
        'smc_controller:\n  ros__parameters:\n    gain_typo: 1.0\n'))
    integer = tmp_path / 'integer.yaml'
    integer.write_text(CONFIG.read_text().replace('    k1: 5.0', '    k1: 5'))
    cases = [(node, {name: value}, CONFIG, words) for node, name, value, words in INVALID]
    malformed = tmp_path / 'malformed.yaml'
    malformed.write_text('smc_controller:\n  ros__parameters:\n    k1: [5.0\n')
    cases += [(CONTROLLER, {}, unknown, "unknown parameter 'gain_typo'"),
              (CONTROLLER, {}, integer, "'k1'"),
              (CONTROLLER, {}, malformed, 'malformed.yaml')]
    results = []
    for i in range(0, len(cases), 4):     # four at a time: two shared cores
        procs = [start_node(node, f, ros_domain, extra_params=p)
                 for node, p, f, _ in cases[i:i + 4]]
        for p in procs:
            out, _ = p.communicate(timeout=60)
            results.append((p.returncode, out))
    for (node, p, f, words), (code, out) in zip(cases, results):
        named = 'valid' in out or "Couldn't parse params file" in out   # range, or the parse
        assert code == 2 and words in out and named, (node, p, f, code, out)


@pytest.mark.load_tolerant   # counts, messages, exit codes
def test_invalid_parameters_are_refused_at_run_time(ros_domain: int) -> None:
    proc = start_node(CONTROLLER, CONFIG, ros_domain)
    try:
        with TestGraph(ros_domain) as g:
            res = []
            for node, name, value, words in INVALID:
                if node != CONTROLLER:
                    continue
                r = g.set_parameters('smc_controller', [Parameter(name, value=value)],
                                     timeout=HANG)[0]
                res.append((name, words, r))
            now = g.get_parameters('smc_controller', ['p', 'k1', 'law', 'odom_timeout'],
                                   timeout=HANG)
    finally:
        out = stop_all([proc])[0]
    assert proc.returncode == 0, out
    values = {name: value for node, name, value, _ in INVALID if node == CONTROLLER}
    for name, words, r in res:
        # the reason names the parameter and the value (ours, or rclpy's own range check)
        assert not r.successful and name in r.reason and str(values[name]) in r.reason, (
            name, r.reason)
    assert now == [0.3, 5.0, 'proposed', 0.5]   # the old values stay
