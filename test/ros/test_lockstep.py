"""
Lockstep: a ROS run over DDS equals the offline simulation (a claimed domain id).

The nodes and ``core.simulate.simulate(..., backend='scalar',
yaw_through_quaternion=True)`` perform one computation: the robot's heading
passes through the Odometry quaternion in both, and the reference's heading
through the MultiDOFJointTrajectory quaternion (here by
:class:`QuatReference`, a wrapper until ``simulate`` does it itself).
"""

from __future__ import annotations

import time

from nav_msgs.msg import Odometry
import numpy as np
import pytest
from ros_helpers import (claim_domain, CONFIG, start_node, stop_all, stop_node, TestGraph,
                         wait_for, wait_for_controller)
from smc_tracker import interface as ifc
from smc_tracker.core.model import yaw_roundtrip
from smc_tracker.core.references import Reference, Trajectory
from smc_tracker.core.simulate import RunSpec, simulate
from smc_tracker.params import load_config
from smc_tracker.wire import decode, encode
from std_msgs.msg import Float64MultiArray

pytestmark = pytest.mark.ros  # every test here talks over rclpy/DDS

DURATION = 6.0   # [s] of Condition 2 (600 steps at dt = 0.01 s)


class QuatReference:
    """A trajectory whose heading went through yaw -> quaternion -> yaw, as in the message."""

    def __init__(self, traj: Trajectory) -> None:
        """Wrap ``traj``."""
        self.traj = traj
        self.duration = traj.duration

    def sample(self, t: float) -> Reference:
        """Return the reference at ``t`` [s] with the round-tripped heading."""
        r = self.traj.sample(t)
        return r._replace(theta=yaw_roundtrip(r.theta))


def _tracking(states: list) -> list:
    """Keep the controller_state messages of computed steps (status 0, not the waiting ones)."""
    i = ifc.CONTROLLER_STATE_FIELDS.index('status')
    return [m for m in states if m.data[i] == float(ifc.STATUS_TRACKING)]


def _run_lockstep(domain: int, duration: float) -> tuple[list, list]:
    common = {'lockstep': True, 'use_sim_time': True}
    procs = [
        start_node('smc_tracker.ros.controller_node', CONFIG, domain, extra_params=common),
        start_node('smc_tracker.ros.reference_node', CONFIG, domain,
                   extra_params={**common, 'duration': duration}),
    ]
    k_steps = int(round(duration / 0.01))
    try:
        with TestGraph(domain) as g:
            odom = g.subscribe('odom', Odometry)
            states = g.subscribe('controller_state', Float64MultiArray)
            # the robot starts once the probe has heard the controller (status 1, waiting):
            # then the controller's writer has matched the probe and no state is missed
            assert wait_for_controller(g, 30.0)
            procs.append(start_node(
                'smc_tracker.ros.robot_node', CONFIG, domain,
                extra_params={**common, 'publish_clock': True, 'max_duration': duration,
                              'lockstep_subscribers': 3}))
            g.wait_for_messages('odom', k_steps + 1, 90.0)
            wait_for(lambda: len(_tracking(states)) >= k_steps, 10.0, g.spin_once)
            time.sleep(0.3)
            g.spin_for(0.3)   # anything extra would show up here
    finally:
        outs = []
        for p in procs:
            stop_node(p)
            outs.append(p.communicate()[0])
        for p, out in zip(procs, outs):
            assert p.returncode == 0, out
    return odom, _tracking(states)


@pytest.mark.load_tolerant   # a lockstep run: no timing in it
def test_lockstep_equals_offline_condition2() -> None:
    cfg = load_config(CONFIG)
    assert cfg.trajectory_name == 'condition2' and cfg.dt == 0.01
    with claim_domain() as domain:
        odom, states = _run_lockstep(domain, DURATION)
    k_steps = int(round(DURATION / cfg.dt))
    # a resent odometry (robot's lockstep_resend) repeats a stamp: keep the first of each
    seen: set[int] = set()
    odom = [m for m in odom if not (decode.time_to_ns(m.header.stamp) in seen
                                    or seen.add(decode.time_to_ns(m.header.stamp)))]
    assert len(odom) == k_steps + 1
    stamps = [decode.odom_to_state(m)[0] for m in odom]
    assert stamps == [ifc.sec_to_ns(k * cfg.dt) for k in range(k_steps + 1)]
    ros = np.array([decode.odom_to_state(m)[1] for m in odom])
    spec = RunSpec(cfg.controller, cfg.initial_pose, cfg.initial_velocity, cfg.disturbance)
    off = simulate(QuatReference(cfg.trajectory), [spec], DURATION, cfg.dt, backend='scalar',
                   yaw_through_quaternion=True)
    x = off.state[0]
    pos_err = np.hypot(ros[:, 0] - x[:, 0], ros[:, 1] - x[:, 1])
    assert np.all(np.isfinite(x))
    assert pos_err.max() <= 1e-6
    # the controller's signals too: one state per odometry it answered, same values
    sig = [decode.controller_state_from_msg(m) for m in states]
    assert len(sig) >= k_steps
    s1 = np.array([s['s1'] for s in sig[:k_steps]])
    tau = np.array([s['tau_r'] for s in sig[:k_steps]])
    assert np.max(np.abs(s1 - off.signals['s1'][0])) <= 1e-6
    assert np.max(np.abs(tau - off.signals['tau_r'][0])) <= 1e-6
    # the disturbance was on (seeded): a run without it differs, so the match is not trivial
    quiet = simulate(QuatReference(cfg.trajectory),
                     [RunSpec(cfg.controller, cfg.initial_pose, cfg.initial_velocity,
                              cfg.disturbance.__class__(enabled=False))],
                     DURATION, cfg.dt, backend='scalar', yaw_through_quaternion=True)
    assert np.max(np.abs(quiet.state[0, :, 0] - ros[:, 0])) > 1e-4


@pytest.mark.load_tolerant   # message counts of a lockstep run
@pytest.mark.parametrize('history', [{'depth': 1000}, {'history': 'keep_all', 'depth': 10}],
                         ids=['keep_last_1000', 'keep_all'])
def test_points_answered_before_the_reader_matched_all_reach_it(history: dict) -> None:
    # the recorder's reader of /reference can match after the loop started (one CI run:
    # "no publisher after 5 s"); the points answered meanwhile wait in the publisher's
    # outbox. Sent at once, a backlog longer than the writer's history lost its oldest
    # points (that run recorded 1081 of 2000); sent in acknowledged bursts, none. The
    # history is set to 1000 here (bursts of 500), so the backlog is 2.5 histories; a
    # burst waits for the readers' acknowledgement, which came about 2.7 s after it.
    # With a KEEP_ALL history (it overwrites nothing, whatever its depth) it goes out at once
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from trajectory_msgs.msg import MultiDOFJointTrajectory
    n = 2500      # odometry stamps answered before any reader
    dt_ns = 10_000_000   # [ns] the config's dt
    with claim_domain() as domain:
        proc = start_node('smc_tracker.ros.reference_node', CONFIG, domain,
                          extra_params={'lockstep': True, 'use_sim_time': True,
                                        'duration': 40.0,
                                        **{f'qos_overrides./reference.publisher.{k}': v
                                           for k, v in history.items()}})
        try:
            with TestGraph(domain) as g:
                qos = QoSProfile(depth=n, reliability=ReliabilityPolicy.RELIABLE)
                pub = g.node.create_publisher(Odometry, 'odom', qos)
                assert wait_for(lambda: pub.get_subscription_count() >= 1, 30.0, g.spin_once)
                for k in range(n):
                    pub.publish(encode.state_to_odom((0.0, 0.0, 0.0, 0.0, 0.0), k * dt_ns))
                    if k % 100 == 99:   # paced, well within the node's odometry reader
                        g.spin_for(0.05)
                g.spin_for(1.0)
                points = g.subscribe('reference', MultiDOFJointTrajectory,
                                     QoSProfile(depth=2 * n,
                                                reliability=ReliabilityPolicy.RELIABLE))
                wait_for(lambda: len(points) >= n, 60.0, g.spin_once)
                g.spin_for(0.3)   # anything extra would show up here
        finally:
            stop_node(proc)
            out = proc.communicate()[0]
        stamps = [decode.time_to_ns(m.header.stamp) for m in points]
        assert stamps == [k * dt_ns for k in range(n)], (len(stamps), out[-2000:])


@pytest.mark.load_tolerant   # message counts of a lockstep controller
def test_first_command_waits_for_the_state_readers() -> None:
    # lockstep_state_subscribers: the first command (which lets the robot step) is held until
    # controller_state has its reader, so that reader gets every row from the first step on
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    common = {'lockstep': True, 'use_sim_time': True}
    with claim_domain() as domain:
        procs = [start_node('smc_tracker.ros.controller_node', CONFIG, domain,
                            extra_params={**common, 'lockstep_state_subscribers': 1}),
                 start_node('smc_tracker.ros.reference_node', CONFIG, domain,
                            extra_params=common)]
        try:
            with TestGraph(domain) as g:
                cmds = g.subscribe('wheel_torques', Float64MultiArray)
                qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
                pub = g.node.create_publisher(Odometry, 'odom', qos)
                # the controller and the reference publisher read odometry
                assert wait_for(lambda: pub.get_subscription_count() >= 2, 30.0, g.spin_once)
                assert g.wait_for_publishers('wheel_torques', 1, 30.0)
                g.spin_for(1.0)   # the trajectory (latched) reaches the controller
                odom0 = encode.state_to_odom((0.0, 0.0, 0.0, 0.0, 0.0), 0)
                pub.publish(odom0)
                g.spin_for(1.5)
                pub.publish(odom0)   # as the robot resends an unanswered odometry
                g.spin_for(1.0)
                held = len(cmds)
                states = g.subscribe('controller_state', Float64MultiArray)
                wait_for(lambda: len(cmds) >= 1, 30.0, g.spin_once)
                g.spin_for(0.3)
        finally:
            outs = stop_all(procs)
    # nothing while held, the resend included; then the one command, once
    assert held == 0, (held, outs[0][-2000:])
    assert len(cmds) == 1, (len(cmds), outs[0][-2000:])
    assert 'first command held for the readers' in outs[0], outs[0][-2000:]
    rows = _tracking(states)
    assert len(rows) == 1, [decode.controller_state_from_msg(m) for m in states]
    assert decode.controller_state_from_msg(rows[0])['t'] == 0.0
