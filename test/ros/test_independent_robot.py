"""
The package's reference_publisher + smc_controller driving an independent robot over DDS.

The robot is ``test/support/independent_unicycle.py`` (50 Hz odometry, cmd_vel in,
no smc_tracker import), in its own process; every test takes its own domain
(``ros_helpers.claim_domain``). What is checked (issues 9 and 11):

- on simulated time (lockstep: the robot steps once the command answering its
  odometry arrived, so one run is the run): the 1 m/s circle's RMS position
  error over the second half below 3 mm, the 3 m/s circle's below 1 cm;
- the end of the trajectory (lockstep): within 2 cm of the end pose from 3 s
  after the end on, mean |v| commanded from 5 s after the end below 0.01 m/s
  (Twist and TwistStamped);
- every start-up order of the three nodes (on the wall clock; what is checked
  has no timing in it): the error at the first tracking step is the robot's
  initial offset (tracking starts on the controller's first step with the
  trajectory);
- a planner's Path (30 poses, a corner, an S-bend; lockstep) is followed within
  2 cm, within the limits, ending at rest within 1 cm of its last pose; a
  second Path mid-run is followed from where the robot is, without a command
  spike;
- bad trajectories and plans, one after the other in one graph: an error
  naming each problem, and no motion.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

from independent_runs import (circle_rms, heard_tracking_and_points, LOCKSTEP_DT, run_graph,
                              run_graphs)
import numpy as np
import pytest
from ros_helpers import claim_domain, wait_for
from smc_tracker.params import defaults

pytestmark = pytest.mark.ros


def _speeds(res: Any) -> np.ndarray:
    return np.abs(res.cmd[:, 0]) if len(res.cmd) else np.zeros(0)


def _lockstep_circle(speed: float, duration: float, rest: float = 0.0,
                     stamped: bool = True) -> Any:
    """One run on simulated time: ``duration`` [s] of circle, then ``rest`` [s] at its end."""
    steps = int(round((duration + rest) / LOCKSTEP_DT))
    with claim_domain() as d:
        res = run_graph(d, {'circle.speed': speed, 'circle.duration': duration}, {}, 0.0,
                        stamped=stamped, from_active=True, lockstep=steps)
    assert res.start_ns == 0 and res.traj is not None, res.outputs[0][-2000:]
    # one odometry per step, stamped k dt, and one command answering each
    assert len(res.odom_t) == steps + 1
    assert np.allclose(res.odom_t, LOCKSTEP_DT * np.arange(steps + 1), atol=1e-9)
    assert len(res.cmd) >= steps
    return res


@pytest.mark.slow
@pytest.mark.load_tolerant   # lockstep: the values do not depend on the CPU's latency
def test_circle_1_m_s_and_3_m_s() -> None:
    duration = 8.0   # [s] of circle; the RMS is over 4 .. 8 s
    rms = circle_rms(_lockstep_circle(1.0, duration), duration)
    rms_fast = circle_rms(_lockstep_circle(3.0, duration), duration)
    print(f'circle RMS over the second half: 1 m/s {1e3 * rms:.3f} mm, '
          f'3 m/s {1e3 * rms_fast:.3f} mm')
    assert rms < 3e-3, rms
    assert rms_fast < 1e-2, rms_fast


@pytest.mark.slow
@pytest.mark.load_tolerant   # lockstep: the values do not depend on the CPU's latency
@pytest.mark.parametrize('stamped', [True, False], ids=['TwistStamped', 'Twist'])
def test_stop_at_the_end_and_hold(stamped: bool) -> None:
    duration, rest = 6.0, 6.5   # [s] of circle, then at rest
    res = _lockstep_circle(1.0, duration, rest, stamped)
    t, err = res.position_error()
    end = res.traj.sample(duration)
    assert end.v == 0.0
    tracking = (t >= 0.5 * duration) & (t <= duration)
    rms = float(np.sqrt(np.mean(err[tracking] ** 2)))
    after3 = res.odom_t >= duration + 3.0
    assert after3.sum() == int(round((rest - 3.0) / LOCKSTEP_DT)) + 1
    pos = res.odom[after3]
    dist = np.hypot(pos[:, 0] - end.x, pos[:, 1] - end.y)
    # commands from 5 s after the end: a stamped one by the stamp it answers, a Twist by
    # its rank (in lockstep the k-th command answers the k-th odometry)
    n_c = len(res.cmd)
    when = res.cmd_stamp if stamped else res.odom_t[:n_c]
    late = when[:n_c] >= duration + 5.0
    mean_v = float(np.mean(np.abs(res.cmd[:n_c][late, 0])))
    held = [s['held'] for s in res.states if s['t'] >= duration + 5.0]
    print(f'{"TwistStamped" if stamped else "Twist"}: max distance to the end pose from 3 s '
          f'after the end {1e3 * dist.max():.2f} mm, mean |v| commanded from 5 s after '
          f'{mean_v:.2e} m/s ({late.sum()} commands), held in {np.mean(held):.3f} of the rows')
    print(f'tracking RMS over {0.5 * duration:g} - {duration:g} s: {1e3 * rms:.3f} mm')
    assert rms < 3e-3
    assert dist.max() < 0.02
    assert late.sum() >= int(round((rest - 5.0) / LOCKSTEP_DT)) and mean_v < 0.01


@pytest.mark.slow
@pytest.mark.load_tolerant   # lockstep: the values do not depend on the CPU's latency
def test_every_start_up_order_tracks_from_the_one_start() -> None:
    offset = 0.3   # [m] the robot starts this far outside the circle's start point
    orders = list(itertools.permutations(('controller', 'reference', 'robot')))
    # the six graphs at once, each on its own domain (run_graphs): what is checked (the
    # start stamp and the error there) does not depend on the CPU's latency.
    # controller_state is kept for a late reader (latched_states): a controller started
    # last tracks at once, before the probe's reader has matched it (a CI run heard its
    # first row 0.76 s after the start when the rows were volatile)
    # The recording runs from the controller's first tracking step (from_active) until the
    # probe heard a tracking row and a reference point (heard_tracking_and_points; 0.5 s at
    # least; beside two busy loops a tracking row once came before any point): from
    # the first odometry it missed the controller's start once, when the six graphs' 18
    # processes started beside two busy loops
    results = run_graphs([(({'circle.speed': 1.0, 'circle.duration': 10.0}, {}, 0.5),
                           {'initial': (2.0 + offset, 0.0, math.pi / 2), 'order': order,
                            'gap': 0.5, 'latched_states': True, 'from_active': True,
                            'until': heard_tracking_and_points})
                          for order in orders])
    # one start (docs/interfaces.md): the reference publisher's, decided at the first odometry
    # it heard; the controller joins the trajectory where it is at its first step (a start
    # already past is not re-based), so the error there is the initial pose's against the
    # reference at (first step - start), the offset itself when the step is the start
    for order, res in zip(orders, results):
        rows = [s for s in res.states if s['status'] == 0.0]
        assert rows, (order, res.outputs[0][-2000:])
        assert res.start_ns is not None and res.traj is not None
        assert res.point_origin_ns == res.start_ns, order   # the stream's start is the same
        first = rows[0]
        late = first['t'] - res.start_ns / 1e9
        assert late >= -1e-6, order
        ref = res.traj.sample(max(0.0, late))
        want = math.hypot(2.0 + offset - ref.x, 0.0 - ref.y)
        e0 = math.hypot(first['xe'], first['ye'])
        print(f'order {order}: first tracking step {late:.3f} s after the start, error there '
              f'{e0:.6f} m')
        assert e0 == pytest.approx(want, abs=1e-3), order
        assert e0 >= offset - 1e-3


def _plan_msg(poses: list[tuple[float, float, float]], frame: str = 'odom') -> Any:
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path as PathMsg
    m = PathMsg()
    m.header.frame_id = frame
    out = []
    for x, y, th in poses:
        ps = PoseStamped()
        ps.header.frame_id = frame
        ps.pose.position.x, ps.pose.position.y = x, y
        if math.isfinite(th):
            ps.pose.orientation.z, ps.pose.orientation.w = math.sin(th / 2), math.cos(th / 2)
        out.append(ps)
    m.poses = out
    return m


def _publish(topic: str, msg: Any, refused: int = 0) -> Any:
    def act(g: Any) -> None:
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        pubs = getattr(g, '_pubs', {})
        g._pubs = pubs
        if topic not in pubs:
            pubs[topic] = g.node.create_publisher(type(msg), topic, qos)
        # under load the controller's reader can match late: publish once it has
        # (latched either way), then leave it time to refuse and log
        wait_for(lambda: pubs[topic].get_subscription_count() > 0, 60.0, g.spin_once)
        pubs[topic].publish(msg)
        if refused:   # until controller_state counts the refusal (its log line is written then)
            from smc_tracker.wire import decode

            def counted() -> bool:
                return any(decode.controller_state_from_msg(m)['rejected'] >= refused
                           for m in g.messages['controller_state'][-20:])
            wait_for(counted, 60.0, g.spin_once)
        else:
            g.spin_for(1.0)
    return act


def _poses() -> list[tuple[float, float, float]]:
    p = [(0.2 * i, 0.0, 0.0) for i in range(10)]                       # straight
    p += [(1.8, 0.2 * i, math.pi / 2) for i in range(1, 8)]            # a 90 degree corner
    p += [(1.8 + 0.2 * i, 1.4 + 0.5 * math.sin(2 * math.pi * i / 13), math.nan)
          for i in range(1, 14)]                                         # an S-bend
    return p


def _lateral(res: Any, t_from: float = 0.0, traj: Any = None) -> np.ndarray:
    """Distance [m] of each odometry position to the tracked path (a dense polyline)."""
    traj = traj or res.traj
    pts = np.array([[r.x, r.y] for r in traj.points])
    out = []
    for x, y in res.odom[res.odom_t - res.start_ns / 1e9 >= t_from][:, :2]:
        a, b = pts[:-1], pts[1:]
        ab = b - a
        u = np.clip(((x - a[:, 0]) * ab[:, 0] + (y - a[:, 1]) * ab[:, 1])
                    / np.maximum((ab ** 2).sum(1), 1e-18), 0.0, 1.0)
        q = a + u[:, None] * ab
        out.append(np.min(np.hypot(q[:, 0] - x, q[:, 1] - y)))
    return np.array(out)


@pytest.mark.load_tolerant   # lockstep: the values do not depend on the CPU's latency
def test_a_planners_path() -> None:
    poses = _poses()
    assert len(poses) == 30
    lim = defaults('smc_controller')
    with claim_domain() as d:
        res = run_graph(d, {}, {}, 0.0, initial=(0.0, 0.0, 0.0),
                        order=('controller', 'robot'), lockstep=int(round(14.0 / LOCKSTEP_DT)),
                        actions=[(0.0, _publish('plan', _plan_msg(poses)))])
    assert res.traj is not None, res.outputs[0][-3000:]
    lat = _lateral(res)
    last = res.odom[-1]
    end_err = math.hypot(last[0] - poses[-1][0], last[1] - poses[-1][1])
    v, w = res.cmd[:, 0], res.cmd[:, 1]
    dv = np.abs(np.diff(v))
    print(f'path: {len(res.traj.points)} timed points, {res.traj.duration:.2f} s; max lateral '
          f'error {1e3 * lat.max():.2f} mm; end {1e3 * end_err:.2f} mm from the last pose, '
          f'final |v| {abs(last[3]):.2e} m/s; max |v| {np.abs(v).max():.3f} m/s, max |w| '
          f'{np.abs(w).max():.3f} rad/s, max |dv| per command {dv.max():.4f} m/s')
    assert lat.max() < 0.02
    assert end_err < 0.01 and abs(last[3]) < 1e-3
    assert np.abs(v).max() <= lim['limits.v_max'] and np.abs(w).max() <= lim['limits.w_max']
    # a second plan mid-run, timed from the robot's speed: test/unit/ros/test_controller_loop.py
    # (over DDS its plan depended on how far the probe lagged the lockstep robot)


@pytest.mark.load_tolerant   # refusals counted, log lines, no motion: no timing in them
def test_bad_trajectories_and_plans_are_refused_with_no_motion() -> None:
    from smc_tracker.core.references import Circle
    from smc_tracker.core.trajectory import from_reference
    from smc_tracker.wire import encode
    good = from_reference(Circle(), 2.0, 0.05)     # 41 points, within max_trajectory_points
    long = from_reference(Circle(), 5.0, 0.05)     # 101 points, beyond it

    def traj(edit: Any) -> Any:
        m = encode.trajectory_to_msg(good, 0, 'odom')
        edit(m)
        return m

    def _empty(m: Any) -> None:
        m.points = []

    def _back(m: Any) -> None:
        m.points[4].time_from_start = m.points[2].time_from_start

    def _nan(m: Any) -> None:
        m.points[7].velocities[0].linear.x = math.nan

    def _frame(m: Any) -> None:
        m.header.frame_id = 'map'

    cases = [
        ('trajectory', traj(_empty), 'trajectory is empty'),
        ('trajectory', traj(_back), 'points[4].time_from_start'),
        ('trajectory', traj(_nan), 'points[7]: velocity[0] = nan'),
        ('trajectory', traj(_frame), "frame_id 'map' is not the odometry frame 'odom'"),
        ('trajectory', encode.trajectory_to_msg(long, 0, 'odom'),
         'more than max_trajectory_points = 50'),
        ('plan', _plan_msg([(1.0, 1.0, 0.0)]), 'a path needs at least 2'),
    ]
    # one graph, the six one after the other: each waits for its own refusal (the count)
    with claim_domain() as d:
        res = run_graph(d, {}, {'max_trajectory_points': 50}, 0.0,
                        initial=(0.0, 0.0, 0.0), order=('controller', 'robot'),
                        actions=[(0.0, _publish(topic, msg, refused=i + 1))
                                 for i, (topic, msg, _text) in enumerate(cases)])
    log = res.outputs[0]
    for _topic, _msg, text in cases:
        assert text in log, (text, log[-3000:])
    assert log.count('refused') >= len(cases) and 'no motion' in log, log[-3000:]
    assert max(s['rejected'] for s in res.states) == len(cases), res.states[-1:]
    assert np.abs(res.cmd).max() == 0.0 if len(res.cmd) else True
    moved = np.hypot(res.odom[:, 0], res.odom[:, 1]).max()
    assert moved == 0.0, moved
    assert all(s['status'] != 0.0 for s in res.states)
