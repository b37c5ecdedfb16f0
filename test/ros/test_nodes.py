"""The nodes as separate processes over DDS (localhost, a claimed private domain id each)."""

from __future__ import annotations

import math
from pathlib import Path
import time

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry, Path as PathMsg
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import (CONFIG, start_node, stop_all, TestGraph,
                         wait_for, wait_for_controller)
from rosgraph_msgs.msg import Clock
from smc_tracker import interface as ifc
from smc_tracker.params import load_config
from smc_tracker.wire import decode, encode
from std_msgs.msg import Bool, Float64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

pytestmark = pytest.mark.ros  # every test here talks over rclpy/DDS

ROBOT = 'smc_tracker.ros.robot_node'
CONTROLLER = 'smc_tracker.ros.controller_node'
REFERENCE = 'smc_tracker.ros.reference_node'
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


HANG = 120.0   # [s] only a hang takes this long


@pytest.mark.load_tolerant   # exit codes and messages
def test_invalid_parameters_stop_the_node(tmp_path: Path, ros_domain: int) -> None:
    bad_file = tmp_path / 'bad.yaml'
    bad_file.write_text(CONFIG.read_text().replace(
        'smc_controller:\n  ros__parameters:\n',
        'smc_controller:\n  ros__parameters:\n    bogus_gain: 1.0\n'))
    procs = [
        start_node(CONTROLLER, CONFIG, ros_domain, extra_params={'p': 1.0}),
        start_node(CONTROLLER, bad_file, ros_domain),
        start_node(ROBOT, CONFIG, ros_domain, extra_params={'robot.mass': -2.0}),
        start_node(CONTROLLER, CONFIG, ros_domain, extra_params={'law': 'bogus'}),
    ]
    outs = []
    for p in procs:
        out, _ = p.communicate(timeout=HANG)
        outs.append((p.returncode, out))
    assert outs[0][0] == 2 and "'p' = 1.0" in outs[0][1] and '(0.0, 1.0)' in outs[0][1]
    assert outs[1][0] == 2 and "unknown parameter 'bogus_gain'" in outs[1][1]
    assert outs[2][0] == 2 and "'robot.mass' = -2.0" in outs[2][1]
    assert outs[3][0] == 2 and "'law' = 'bogus'" in outs[3][1] and 'proposed' in outs[3][1]


@pytest.mark.load_tolerant   # simulated time, driven by the test's /clock
def test_reference_publisher_publishes_path_reference_and_finished(ros_domain: int) -> None:
    """
    ``start_mode time`` on simulated time: the start at ``start_time``, the points, the end.

    The test publishes /clock in 10 ms steps, the next one once the point of the last
    arrived (a second at most: a point the node's reader check skipped); every point's
    stamp is its clock time, so ``stamp - start_time`` is its trajectory time.
    """
    cfg = load_config(CONFIG)
    start, dt = 1_000_000_000, 10_000_000   # [ns] start_time 1 s, the node's period
    with TestGraph(ros_domain) as g:
        refs = g.subscribe('reference', MultiDOFJointTrajectory)
        fin = g.subscribe('reference_finished', Bool, LATCHED)
        clock = g.node.create_publisher(Clock, '/clock', 10)
        proc = start_node(REFERENCE, CONFIG, ros_domain,
                          extra_params={'use_sim_time': True, 'start_mode': 'time',
                                        'start_time': 1e-9 * start, 'duration': 1.0,
                                        'frame_id': 'map'})
        try:
            assert wait_for(lambda: clock.get_subscription_count() >= 1, HANG, g.spin_once)
            assert g.wait_for_publishers('reference', 1, HANG)
            end = time.monotonic() + HANG
            k = 0
            while not any(m.data for m in fin):
                assert time.monotonic() < end, f'not finished at clock {k * dt} ns'
                k += 1
                n = len(refs)
                clock.publish(Clock(clock=encode.ns_to_time(k * dt)))
                if k * dt >= start:   # a point of this step: wait for it (or a second)
                    wait_for(lambda: len(refs) > n, 1.0, g.spin_once)
            # transient local: a late subscriber still gets the path
            path = g.subscribe('reference_path', PathMsg, LATCHED)
            g.wait_for_messages('reference_path', 1, HANG)
        finally:
            stop_all([proc])
    assert len(refs) >= 20, len(refs)   # of the 101 steps of 1 s
    assert path and path[0].header.frame_id == 'map' and len(path[0].poses) > 10
    p0 = path[0].poses[0].pose.position
    assert (p0.x, p0.y) == pytest.approx((5.0, 3.0))
    assert fin[-1].data is True   # latched: the last state is 'finished'
    stamps = [decode.time_to_ns(m.header.stamp) for m in refs]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    # content: the trajectory at time_from_start (condition 2: 5 m/s straight at pi/4),
    # started at start_time: a point's trajectory time is its stamp less the start
    end = cfg.trajectory.sample(1.0)   # after the 1 s of the run: its end pose, at rest
    for stamp, m in zip(stamps, refs):
        _, r = decode.msg_to_reference(m)
        assert stamp % dt == 0 and start <= stamp <= start + 1_000_000_000 + dt, stamp
        assert r.t == pytest.approx(1e-9 * (stamp - start), abs=1e-9), (stamp, r.t)
        at = cfg.trajectory.sample(r.t)
        want = ((end.x, end.y, end.theta, 0.0, 0.0) if stamp > start + 1_000_000_000
                else (at.x, at.y, at.theta, at.v, at.w))
        assert (r.x, r.y, r.theta, r.v, r.w) == pytest.approx(want, abs=1e-9), (stamp, r)
        assert m.header.frame_id == 'map'


@pytest.mark.load_tolerant   # in-process: what the node made, no timing
def test_the_odometry_subscription_it_destroys_has_no_event_handler(ros_domain: int) -> None:
    """
    No QoS event of it can be queued in the events executor when it goes (InvalidHandle).

    Its other subscriptions keep the incompatible-QoS warning.
    """
    import rclpy
    from rclpy.context import Context
    from smc_tracker.ros.reference_node import ReferencePublisher
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    node = ReferencePublisher(context=ctx)
    try:
        assert node.odom_sub is not None and node.odom_sub.event_handlers == []
        assert all(sub.event_handlers for sub in node.subscriptions if sub is not node.odom_sub)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)


@pytest.mark.load_tolerant   # causal bounds: the start between the odometry sent and heard
def test_reference_publisher_drops_its_odometry_subscription_once_started(ros_domain: int) -> None:
    """Started by the first odometry, the node no longer reads /odom (nor matches it)."""
    with TestGraph(ros_domain) as g:
        refs = g.subscribe('reference', MultiDOFJointTrajectory)
        odom_pub = g.node.create_publisher(Odometry, 'odom', 10)
        proc = start_node(REFERENCE, CONFIG, ros_domain, extra_params={'duration': 30.0})
        try:
            # before the start: the reference publisher reads the odometry
            assert wait_for(lambda: odom_pub.get_subscription_count() >= 1, HANG, g.spin_once)
            assert not refs
            deadline = time.monotonic() + HANG
            first_sent = time.time_ns()
            while not refs:   # until the start was heard (the first point arrives)
                odom_pub.publish(encode.state_to_odom((0.0, 0.0, 0.0, 0.0, 0.0), time.time_ns()))
                g.spin_for(0.05)
                assert time.monotonic() < deadline, f'no reference after {HANG} s of odometry'
            heard = time.time_ns()
            # started: the subscription is gone, the points keep coming
            assert wait_for(lambda: odom_pub.get_subscription_count() == 0, HANG, g.spin_once)
            n = len(refs)
            assert wait_for(lambda: len(refs) > n, HANG, g.spin_once)
        finally:
            stop_all([proc])
    # the run started at an odometry: after the first was sent, before a point was heard
    stamp, r = decode.msg_to_reference(refs[0])
    began = decode.time_to_ns(refs[0].header.stamp) - round(r.t * 1e9)
    assert first_sent <= began + 1_000 and began <= heard, (first_sent, began, heard)


@pytest.mark.load_tolerant   # values on the robot's own simulated time, no rate
def test_robot_publishes_odom_and_clock_and_stops_without_commands(ros_domain: int) -> None:
    procs = []
    try:
        with TestGraph(ros_domain) as g:
            odom = g.subscribe('odom', Odometry)
            clock = g.subscribe('/clock', Clock,
                                QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
            procs.append(start_node(
                ROBOT, CONFIG, ros_domain,
                extra_params={'publish_clock': True, 'frame_id': 'world',
                              'child_frame_id': 'chassis', 'initial.v': 1.0,
                              'command_timeout': 0.2, 'velocity.vdot_max': 0.25}))
            # at rest (4 s of braking: a reader that matched late still hears some) and some
            # clock heard
            assert wait_for(lambda: len(odom) > 10 and odom[-1].twist.twist.linear.x == 0.0
                            and len(clock) > 0, HANG, g.spin_once), len(odom)
    finally:
        stop_all(procs)
    m = odom[-1]
    assert m.header.frame_id == 'world' and m.child_frame_id == 'chassis'
    assert m.pose.covariance[0] == pytest.approx(1e-6) and m.pose.covariance[14] == 1e6
    assert m.twist.covariance[35] == pytest.approx(1e-6)
    # no command at all: the robot brakes from 1 m/s to rest at 0.25 m/s^2 (4 s)
    v = [o.twist.twist.linear.x for o in odom]
    t = [decode.time_to_ns(o.header.stamp) * 1e-9 for o in odom]
    moving = [(ti, vi) for ti, vi in zip(t, v) if vi > 0.0]
    assert moving and all(vi == pytest.approx(1.0 - 0.25 * ti, abs=1e-9) for ti, vi in moving)
    assert all(b <= a for a, b in zip(v, v[1:])) and v[-1] == 0.0
    # stamps are the simulation time k dt of /clock (the probe may miss some: no gap check)
    stamps = [decode.time_to_ns(o.header.stamp) for o in odom]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    assert all(s % 10_000_000 == 0 for s in stamps)
    clocks = {decode.time_to_ns(c.clock) for c in clock}
    assert all(c % 10_000_000 == 0 for c in clocks)
    assert set(stamps) & clocks


def _closed_loop(ros_domain: int, ctl: dict, rob: dict, seconds: float,
                 during=None, before=None) -> tuple[list, list]:
    """
    Run the graph in lockstep on simulated time for ``seconds`` of it.

    The robot publishes /clock and steps once the command answering its odometry
    has arrived and its two odometry readers (controller, reference publisher)
    have matched: the run is the same whatever the machine's load. ``before``
    runs against the started controller before the robot starts, ``during``
    once ``seconds`` of steps were heard.
    """
    sim = {'use_sim_time': True, 'lockstep': True}
    procs = [start_node(CONTROLLER, CONFIG, ros_domain, extra_params={**ctl, **sim}),
             start_node(REFERENCE, CONFIG, ros_domain, extra_params=sim)]
    try:
        with TestGraph(ros_domain) as g:
            states = g.subscribe('controller_state', Float64MultiArray)
            # the robot (and so the run) starts once the probe has heard the controller
            # (status 1, waiting): its writer has matched the probe, no step is missed
            assert wait_for_controller(g, HANG)
            first = before(g) if before is not None else None
            procs.append(start_node(ROBOT, CONFIG, ros_domain,
                                    extra_params={**rob, **sim, 'publish_clock': True,
                                                  'lockstep_subscribers': 2}))
            # count control steps, not wall time: a loaded machine slows the whole graph
            n = int(seconds / 0.01)
            wait_for(lambda: len(_tracking(states)) >= n, HANG, g.spin_once)
            extra = during(g, states) if during is not None else first
    finally:
        outs = stop_all(procs)
    for proc, out in zip(procs, outs):
        assert proc.returncode == 0, out
    return [decode.controller_state_from_msg(m) for m in _tracking(states)], extra


def _tracking(states: list) -> list:
    """Keep the controller_state messages of computed steps (status 0, not waiting or stops)."""
    i = ifc.CONTROLLER_STATE_FIELDS.index('status')
    return [m for m in states if m.data[i] == float(ifc.STATUS_TRACKING)]


def _assert_converges(states: list[dict]) -> None:
    err = [math.hypot(s['xe'], s['ye']) for s in states]
    assert len(err) > 200
    assert err[0] > 5.0                   # condition 2 starts 5.8 m away
    assert max(err[-20:]) < 0.1 * err[0]  # the loop closed: the error shrank tenfold
    assert all(math.isfinite(e) for e in err)


@pytest.mark.load_tolerant   # lockstep: the same run under any load
@pytest.mark.parametrize('cmd_type', ['stamped', 'unstamped'])
def test_cmd_vel_mode_closes_the_loop(cmd_type: str, ros_domain: int) -> None:
    states, _ = _closed_loop(ros_domain, {'output_mode': 'cmd_vel', 'cmd_vel_type': cmd_type},
                             {'input_mode': 'velocity', 'cmd_vel_type': cmd_type}, 5.0)
    _assert_converges(states)


@pytest.mark.load_tolerant   # lockstep: the same run under any load
def test_torque_mode_closes_the_loop_and_parameters_change_at_run_time(ros_domain: int) -> None:
    def before(g: TestGraph) -> dict:
        """Set through the running controller's parameter service, before the first step."""
        ok = g.set_parameters('smc_controller', [Parameter('law', value='sign'),
                                                 Parameter('k1', value=6.0)])
        bad = g.set_parameters('smc_controller', [Parameter('p', value=1.0)])
        bad += g.set_parameters('smc_controller', [Parameter('k1', value=-1.0)])
        bad += g.set_parameters('smc_controller', [Parameter('law', value='bogus')])
        bad += g.set_parameters('smc_controller', [Parameter('dt', value=0.02)])
        now = g.get_parameters('smc_controller', ['law', 'k1', 'p', 'dt'])
        return {'ok': ok, 'bad': bad, 'now': now}

    states, res = _closed_loop(ros_domain, {}, {}, 10.0, before=before)
    _assert_converges(states[:1000])
    assert all(r.successful for r in res['ok'])
    assert [r.successful for r in res['bad']] == [False] * 4
    reasons = [r.reason for r in res['bad']]
    assert "'p' = 1.0" in reasons[0] and '(0.0, 1.0)' in reasons[0]
    assert 'k1' in reasons[1]
    assert "'law' = 'bogus'" in reasons[2]
    assert 'read-only' in reasons[3]
    assert res['now'] == ['sign', 6.0, 0.3, 0.01]   # old values kept
    # the change is applied: law (18) has R(s) = 1 (the default, law (21), never exactly);
    # the refused values changed nothing (rows off it are named in the failure)
    odd = [(i, s['r1'], s['r2'], s['mode']) for i, s in enumerate(states[:1000])
           if not (s['r1'] == 1.0 and s['r2'] == 1.0)]
    assert len(odd) <= 50 and not [o for o in odd if o[0] >= 900], odd[:10]


@pytest.mark.load_tolerant   # no DDS
def test_twist_types_match_modes() -> None:
    # sanity of the message classes the modes use (guards a swapped import)
    assert TwistStamped().twist.__class__ is Twist
