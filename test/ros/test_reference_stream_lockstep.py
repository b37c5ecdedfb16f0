"""
One start over DDS: the ``reference`` stream is the reference the controller tracked.

A lockstep run on simulation time (reference_publisher, smc_controller with
the ``trajectory`` input, sim_robot): every streamed point equals the
trajectory announced on ``active_trajectory`` at its announced start, and
every control step's errors (``controller_state`` xe, ye, the) are those of
the odometry against the streamed point of the same stamp. The same
comparison with the stream one control period (10 ms) late fails by
centimetres (Condition 2 runs at 5 m/s), so the check can fail. A bag of
only ``odom`` and ``reference`` of the run gives the same errors in
``analyze``.
"""

from __future__ import annotations

import math
from pathlib import Path
import time

from bagfactory import TS
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from ros_helpers import (claim_domain, CONFIG, start_node, stop_node, TestGraph, wait_for,
                         wait_for_controller)
from rosbags.rosbag2 import StoragePlugin, Writer
from smc_tracker import interface as ifc
from smc_tracker.analysis.bags import analyze_bags
from smc_tracker.core.model import posture_error
from smc_tracker.core.ops import SCALAR
from smc_tracker.wire import decode
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

pytestmark = pytest.mark.ros  # every test here talks over rclpy/DDS

DURATION = 3.0   # [s] of Condition 2 (300 steps at dt = 0.01 s)
DT_NS = 10_000_000


def _first_of_each_stamp(msgs: list) -> dict[int, object]:
    out: dict[int, object] = {}
    for m in msgs:   # a resent odometry is answered again: the first answer counts
        out.setdefault(decode.time_to_ns(m.header.stamp), m)
    return out


def _run(domain: int, start: dict) -> tuple[list, list, list, list, list[str]]:
    common = {'lockstep': True, 'use_sim_time': True}
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    # the first command waits for two readers of it: the robot's and the probe's, which
    # subscribes once it has heard the robot's first odometry (resent until answered), so
    # the probe's reader of odom has matched before the first step
    procs = [
        start_node('smc_tracker.ros.controller_node', CONFIG, domain,
                   extra_params={**common, 'lockstep_command_subscribers': 2}),
        start_node('smc_tracker.ros.reference_node', CONFIG, domain,
                   extra_params={**common, 'duration': DURATION, **start}),
    ]
    k_steps = int(round(DURATION / 0.01))
    outs: list[str] = []
    try:
        with TestGraph(domain) as g:
            odom = g.subscribe('odom', Odometry)
            refs = g.subscribe('reference', MultiDOFJointTrajectory)
            states = g.subscribe('controller_state', Float64MultiArray)
            active = g.subscribe('active_trajectory', MultiDOFJointTrajectory, latched)
            assert wait_for_controller(g, 30.0)
            assert g.wait_for_publishers('reference', 1, 30.0)
            procs.append(start_node(
                'smc_tracker.ros.robot_node', CONFIG, domain,
                extra_params={**common, 'publish_clock': True, 'max_duration': DURATION,
                              'lockstep_subscribers': 3}))
            g.wait_for_messages('odom', 1, 60.0)
            g.subscribe('wheel_torques', Float64MultiArray)
            g.wait_for_messages('odom', k_steps + 1, 90.0)
            wait_for(lambda: len(_first_of_each_stamp(refs)) >= k_steps + 1, 20.0,
                     g.spin_once)
            time.sleep(0.3)
            g.spin_for(0.3)
    finally:
        for p in procs:
            stop_node(p)
            outs.append(p.communicate()[0] or '')
    return odom, refs, states, active, outs


def _errors_against(odom: dict, points: dict, states: list, lag_ns: int) -> tuple[float, int]:
    """Largest difference of the controller's errors and odometry vs the point lag_ns earlier."""
    worst, n = 0.0, 0
    seen: set[int] = set()
    for m in states:
        row = decode.controller_state_from_msg(m)
        if row['status'] != ifc.STATUS_TRACKING:
            continue
        stamp = ifc.sec_to_ns(row['t'])
        if stamp in seen:   # a resent odometry answered again: the first answer counts
            continue
        seen.add(stamp)
        o, p = odom.get(stamp), points.get(stamp - lag_ns)
        assert o is not None, stamp
        if p is None:
            continue
        _, (x, y, th, _, _) = decode.odom_to_state(o)
        _, r = decode.msg_to_reference(p)
        xe, ye, the = posture_error(SCALAR, x, y, th, r.x, r.y, r.theta)
        worst = max(worst, abs(xe - row['xe']), abs(ye - row['ye']),
                    abs(math.remainder(the - row['the'], 2.0 * math.pi)))
        n += 1
    return worst, n


def _bag(path: Path, odom: list, refs: list) -> Path:
    """Write ``odom`` and ``reference`` only, as another recorder would."""
    with Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as w:
        conns = {t: w.add_connection(f'/{t}', typ, typestore=TS)
                 for t, typ in (('odom', ifc.ODOM_TYPE), ('reference', ifc.TRAJECTORY_TYPE))}
        msgs = [('odom', m) for m in odom] + [('reference', m) for m in refs]
        msgs.sort(key=lambda tm: decode.time_to_ns(tm[1].header.stamp))
        for i, (topic, m) in enumerate(msgs):
            w.write(conns[topic], i + 1, serialize_message(m))
    return path


@pytest.mark.load_tolerant   # a lockstep run: no timing in it
@pytest.mark.parametrize('start', [{'start_mode': 'odom'},
                                   {'start_mode': 'time', 'start_time': 0.0}],
                         ids=['odom', 'time_zero'])
def test_reference_stream_is_the_tracked_reference(start: dict, tmp_path: Path) -> None:
    with claim_domain() as domain:
        odom_msgs, ref_msgs, states, active, outs = _run(domain, start)
    odom = _first_of_each_stamp(odom_msgs)
    points = _first_of_each_stamp(ref_msgs)
    k_steps = int(round(DURATION / 0.01))
    assert len(odom) == k_steps + 1, (len(odom_msgs), len(ref_msgs), len(states), len(active),
                                      '\n'.join(o[-3000:] for o in outs))
    assert sorted(points) == sorted(odom), (len(points), len(odom))
    # the trajectory tracked, with the start the controller announced
    assert len(active) == 1, len(active)
    s0, _, tracked = decode.msg_to_trajectory(active[0])
    assert s0 == 0   # the robot's clock starts at 0: the first odometry's stamp
    worst_traj = 0.0
    for stamp, p in points.items():
        st, r = decode.msg_to_reference(p)
        k = int(round((stamp - s0) / DT_NS))
        want = tracked.sample(k * 0.01)
        worst_traj = max(worst_traj, math.hypot(r.x - want.x, r.y - want.y),
                         abs(math.remainder(r.theta - want.theta, 2.0 * math.pi)))
        assert ifc.sec_to_ns(float(p.points[0].time_from_start.sec)
                             + 1e-9 * p.points[0].time_from_start.nanosec) == stamp - s0
    assert worst_traj < 1e-9, worst_traj
    # the controller's errors are the odometry's against the streamed point of its stamp
    worst, n = _errors_against(odom, points, states, 0)
    assert n >= k_steps   # the odometry at the end may be answered too
    assert worst < 1e-9, worst
    # one control period late, the same comparison fails by centimetres: the check can fail
    late, n_late = _errors_against(odom, points, states, DT_NS)
    assert n_late == n - 1 and late > 0.01, late
    # a bag of only odom and reference: analyze gives the controller's errors
    bag = _bag(tmp_path / 'stream_only', odom_msgs, ref_msgs)
    res = analyze_bags([str(bag)])[0]
    assert res['run'].reference_source.startswith('/reference (point stream')
    rows = {ifc.sec_to_ns(row['t']): row for row in map(decode.controller_state_from_msg, states)
            if row['status'] == ifc.STATUS_TRACKING}
    series = res['series']
    ts = [ifc.sec_to_ns(t) + ifc.sec_to_ns(res['run'].t0) for t in series.t]
    both = [i for i, t in enumerate(ts) if t in rows]
    assert len(both) == n
    for name in ('xe', 'ye', 'the'):
        got = series.signal(name)[both]
        want = np.array([rows[ts[i]][name] for i in both])
        assert np.max(np.abs(got - want)) < 1e-9, name
    assert any('tracking the trajectory from 0.000 s' in out for out in outs)
