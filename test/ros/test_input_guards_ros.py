"""
The real smc_controller against inputs that used to wind it up, lock it out or send it sprinting.

The controller runs as its own process (cmd_vel mode, TwistStamped) on a
claimed domain; the test process is the robot: an ideal unicycle in the
probe node that publishes odometry at 100 Hz (its own stamps, frame and
timer, no package code) and applies the latest command, which it drops
after 0.3 s as a drive would. A 1 m/s circle (radius 2 m) is sent on
``trajectory`` once. After 3 s of tracking each case injects its fault:

- the robot blocked for 2 s (odometry v = 0, the pose fixed), then freed;
- a burst of 10,000 odometry messages;
- the controller stopped with SIGSTOP for 2 s;
- one odometry message stamped in 2038;
- odometry in the ``map`` frame (2 m off) for 1 s;
- odometry stamped 0 from the start (no tracking at all);
- ``use_sim_time`` set true at run time.

Each asserts on counts and one-sided bounds: no command above the reference
speed plus ``catch_up_margin`` (1 + 1 m/s), the statuses seen, the number of
log lines, the trajectory announced again (or not), and tracking once the
input is good again. ``python test/ros/test_input_guards_ros.py`` prints the
figures of every case (max command, bound, statuses, rejections).
"""

from __future__ import annotations

import math
import os
import signal
import sys
import time
from typing import Any, Callable

import pytest
from ros_helpers import claim_domain, CONFIG, start_node, stop_all, TestGraph, wait_for
from smc_tracker import interface as ifc

pytestmark = pytest.mark.ros

NS = 1_000_000_000
CONTROLLER = 'smc_tracker.ros.controller_node'
SPEED = 1.0          # [m/s] circle speed
MARGIN = 1.0         # [m/s] catch_up_margin (the default)
FAULT_AT = 3.0       # [s] of tracking before the fault
RUN = 12.0           # [s] of tracking in all
PERIOD = 0.01        # [s] odometry period of the probe robot
CMD_TIMEOUT = 0.3    # [s] the probe robot drops an older command


class ProbeRobot:
    """An ideal unicycle on the probe node; ``blocked``, ``frame``, ``stamp`` as the case sets."""

    def __init__(self, g: TestGraph) -> None:
        """Create the odometry publisher, the cmd_vel subscription and the 100 Hz timer."""
        from geometry_msgs.msg import TwistStamped
        from nav_msgs.msg import Odometry
        from rclpy.clock import Clock, ClockType
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        self.g = g
        self.Odometry = Odometry
        self.s = [2.0, 0.0, math.pi / 2, 0.0, 0.0]       # x, y, theta, v, w on the circle
        self.cmd = (0.0, 0.0)
        self.cmd_wall: float | None = None
        self.blocked = False
        self.frame = 'odom'
        self.offset = 0.0                                  # [m] x offset of the frame
        self.stamp: Callable[[int], int] = lambda now: now
        self.cmds: list[tuple[float, float, int, float]] = []   # v, w, stamp [ns], rx [s]
        self.published = 0
        self.last: int | None = None
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pub = g.node.create_publisher(Odometry, 'odom', qos)
        g.node.create_subscription(TwistStamped, 'cmd_vel', self._on_cmd, qos)
        self.timer = g.node.create_timer(PERIOD, self.tick,
                                         clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _on_cmd(self, msg: Any) -> None:
        v, w = float(msg.twist.linear.x), float(msg.twist.angular.z)
        stamp = msg.header.stamp.sec * NS + msg.header.stamp.nanosec
        self.cmds.append((v, w, stamp, time.time()))
        self.cmd, self.cmd_wall = (v, w), time.monotonic()

    def now(self) -> int:
        """Return the probe's ROS clock [ns] (system time)."""
        return int(self.g.node.get_clock().now().nanoseconds)

    def message(self, stamp: int) -> Any:
        """Return the odometry message of the current state at ``stamp`` [ns]."""
        m = self.Odometry()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp, NS)
        m.header.frame_id = self.frame
        m.child_frame_id = 'base_link'
        x, y, th, v, w = self.s
        m.pose.pose.position.x = x + self.offset
        m.pose.pose.position.y = y
        m.pose.pose.orientation.z, m.pose.pose.orientation.w = math.sin(th / 2), math.cos(th / 2)
        m.twist.twist.linear.x, m.twist.twist.angular.z = v, w
        return m

    def tick(self) -> None:
        """Move along the arc of the command in force for the measured time; publish."""
        now = self.now()
        if self.cmd_wall is None or time.monotonic() - self.cmd_wall > CMD_TIMEOUT:
            self.cmd = (0.0, 0.0)
        if self.blocked:
            self.s[3] = self.s[4] = 0.0
        elif self.last is not None:
            v, w = self.cmd
            tau = (now - self.last) / NS
            x, y, th = self.s[0], self.s[1], self.s[2]
            if abs(w) < 1e-9:
                x, y = x + v * tau * math.cos(th), y + v * tau * math.sin(th)
            else:
                x += v / w * (math.sin(th + w * tau) - math.sin(th))
                y -= v / w * (math.cos(th + w * tau) - math.cos(th))
            self.s = [x, y, th + w * tau, v, w]
        self.last = now
        self.pub.publish(self.message(self.stamp(now)))
        self.published += 1


def _state(msg: Any) -> dict[str, float]:
    from smc_tracker.wire import decode
    return decode.controller_state_from_msg(msg)


def run_case(domain: int, fault: Callable[[TestGraph, ProbeRobot, Any], None] | None,
             run: float = RUN, wait_tracking: bool = True,
             stamp: Callable[[int], int] | None = None) -> dict[str, Any]:
    """
    Run the controller with the probe robot; ``fault`` at FAULT_AT s of tracking.

    ``stamp`` maps the probe's clock [ns] to the odometry stamps (default: the clock).
    """
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from smc_tracker.core.references import Circle
    from smc_tracker.core.trajectory import from_reference
    from smc_tracker.wire import decode, encode
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import MultiDOFJointTrajectory
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    proc = start_node(CONTROLLER, CONFIG, domain,
                      extra_params={'output_mode': 'cmd_vel', 'cmd_vel_type': 'stamped'})
    out: dict[str, Any] = {}
    try:
        with TestGraph(domain) as g:
            states = g.subscribe('controller_state', Float64MultiArray)
            diags = g.subscribe('/diagnostics', DiagnosticArray)
            active = g.subscribe('active_trajectory', MultiDOFJointTrajectory, latched)
            robot = ProbeRobot(g)
            if stamp is not None:
                robot.stamp = stamp
            traj = from_reference(Circle(speed=SPEED, duration=60.0), 60.0, 0.05)
            tpub = g.node.create_publisher(MultiDOFJointTrajectory, 'trajectory', latched)
            tpub.publish(encode.trajectory_to_msg(traj, 0, 'odom'))
            if wait_tracking:
                assert wait_for(lambda: len(active) > 0, 60.0, g.spin_once), 'no tracking'
            else:
                g.spin_for(2.0)
            t0 = time.monotonic()
            g.spin_for(FAULT_AT)
            out['fault_rx'] = time.time()
            if fault is not None:
                fault(g, robot, proc)
            g.spin_for(max(0.0, run - (time.monotonic() - t0)))
            out.update(cmds=list(robot.cmds), published=robot.published,
                       states=[_state(m) for m in states],
                       active=[decode.msg_to_trajectory(m)[0] for m in active], robot=robot,
                       diagnostics=[(int.from_bytes(st.level, 'little'), st.message)
                                    for m in diags for st in m.status])
    finally:
        out['log'] = stop_all([proc])[0]
    out['returncode'] = proc.returncode
    return out


def _summary(res: dict[str, Any]) -> dict[str, Any]:
    after = [c for c in res['cmds'] if c[3] >= res['fault_rx']]
    statuses = [int(s['status']) for s in res['states']]
    return {'max |v| commanded [m/s]': max((abs(c[0]) for c in res['cmds']), default=0.0),
            'max |v| after the fault [m/s]': max((abs(c[0]) for c in after), default=0.0),
            'bound |v_r| + margin [m/s]': SPEED + MARGIN,
            'statuses': sorted(set(statuses)),
            'rejected': int(res['states'][-1]['rejected']) if res['states'] else None,
            'announced starts [s]': [a / NS for a in res['active']],
            'odometry published': res['published']}


def _log_lines(res: dict[str, Any], text: str, since_fault: bool = False) -> int:
    """Count the controller's log lines holding ``text`` (logged after the fault)."""
    n = 0
    for line in res['log'].splitlines():
        if text not in line:
            continue
        if since_fault:   # '[WARN] [1797918381.879325785] [smc_controller]: ...'
            t = float(line.split('] [', 1)[1].split(']', 1)[0])
            if t < res['fault_rx']:
                continue
        n += 1
    return n


def _tracks_at_the_end(res: dict[str, Any]) -> bool:
    tail = res['states'][-50:]
    return len(tail) == 50 and all(s['status'] == 0.0 for s in tail)


def _bounded(res: dict[str, Any]) -> None:
    top = max(abs(c[0]) for c in res['cmds'])
    assert top <= SPEED + MARGIN + 1e-9, _summary(res)


# the faults ------------------------------------------------------------------------------
def block(g: TestGraph, robot: ProbeRobot, proc: Any) -> None:
    """Block the robot for 2 s (odometry v = 0, the pose fixed)."""
    robot.blocked = True
    g.spin_for(2.0)
    robot.blocked = False


def burst(g: TestGraph, robot: ProbeRobot, proc: Any) -> None:
    """Publish 10,000 odometry messages as fast as the probe can."""
    for _ in range(10_000):
        robot.pub.publish(robot.message(robot.now()))
        robot.published += 1


def sigstop(g: TestGraph, robot: ProbeRobot, proc: Any) -> None:
    """Stop the controller for 2 s (SIGSTOP, SIGCONT)."""
    os.kill(proc.pid, signal.SIGSTOP)
    try:
        g.spin_for(2.0)
    finally:
        os.kill(proc.pid, signal.SIGCONT)


def future_stamp(g: TestGraph, robot: ProbeRobot, proc: Any) -> None:
    """Publish one odometry stamped in 2038 (the largest int32 seconds)."""
    robot.pub.publish(robot.message((2 ** 31 - 1) * NS))
    robot.published += 1


def map_frame(g: TestGraph, robot: ProbeRobot, proc: Any) -> None:
    """Publish the odometry in ``map`` (2 m off) for 1 s."""
    before = robot.published
    robot.frame, robot.offset = 'map', 2.0
    g.spin_for(1.0)
    robot.frame, robot.offset = 'odom', 0.0
    robot.map_messages = robot.published - before   # type: ignore[attr-defined]


def sim_time(g: TestGraph, robot: ProbeRobot, proc: Any) -> None:
    """Set use_sim_time true on the running controller."""
    from rclpy.parameter import Parameter
    robot.sim_result = g.set_parameters(   # type: ignore[attr-defined]
        'smc_controller', [Parameter('use_sim_time', value=True)])[0]


# the tests --------------------------------------------------------------------------------
def test_a_blocked_robot_does_not_wind_up_the_command_and_is_reported(ros_domain: int) -> None:
    res = run_case(ros_domain, block)
    assert res['returncode'] == 0, res['log']
    during = [c for c in res['cmds'] if res['fault_rx'] + 0.1 <= c[3] <= res['fault_rx'] + 2.0]
    # from the measured speed (0): one period of the acceleration limit (20 m/s^2), no more
    assert during and max(abs(c[0]) for c in during) <= 0.5, _summary(res)
    _bounded(res)
    # (before the fault the first commands may go out before the probe's reader matched)
    assert _log_lines(res, 'robot not following the commands', True) == 1, res['log']
    assert _log_lines(res, 'robot following the commands again', True) == 1, res['log']
    # /diagnostics said so (WARN, 1 Hz: the 2 s of the block hold one at least)
    assert any(lv == 1 and msg.startswith('robot not following') for lv, msg in
               res['diagnostics']), res['diagnostics']
    assert _tracks_at_the_end(res), _summary(res)


def test_a_burst_of_odometry_does_not_wind_up_the_command(ros_domain: int) -> None:
    res = run_case(ros_domain, burst)
    assert res['returncode'] == 0, res['log']
    _bounded(res)
    assert _tracks_at_the_end(res), _summary(res)


def test_a_stalled_controller_retimes_the_trajectory_and_does_not_sprint(
        ros_domain: int) -> None:
    res = run_case(ros_domain, sigstop)
    assert res['returncode'] == 0, res['log']
    _bounded(res)
    # announced again, its start moved by at least the stall (2 s; one-sided: a loaded
    # machine may stall the controller again, each further gap re-times it once more)
    starts = res['active']
    assert len(starts) >= 2 and starts[1] - starts[0] >= 1.5 * NS, starts
    assert all(b > a for a, b in zip(starts, starts[1:])), starts
    assert _log_lines(res, 're-timed by') == len(starts) - 1, res['log']
    # no command answers odometry older than stamp_tolerance (1 s) when it was computed:
    # at its receipt a command's odometry is at most that plus the delivery old
    after = [c for c in res['cmds'] if c[3] >= res['fault_rx'] and c[0] != 0.0]
    assert after and max(c[3] - c[2] / NS for c in after) <= 1.5, _summary(res)
    assert _tracks_at_the_end(res), _summary(res)


def test_one_far_future_stamp_is_rejected_and_locks_nothing_out(ros_domain: int) -> None:
    res = run_case(ros_domain, future_stamp)
    assert res['returncode'] == 0, res['log']
    assert res['states'][-1]['rejected'] == 1.0, _summary(res)
    assert _log_lines(res, 'odom rejected') == 1 and _log_lines(res, 'ahead of the clock') == 1
    assert _tracks_at_the_end(res), _summary(res)
    _bounded(res)


def test_odometry_in_another_frame_mid_run_is_rejected_then_tracked(ros_domain: int) -> None:
    res = run_case(ros_domain, map_frame)
    assert res['returncode'] == 0, res['log']
    n_map = res['robot'].map_messages
    assert n_map > 50 and res['states'][-1]['rejected'] == float(n_map), (n_map, _summary(res))
    assert 4 in {int(s['status']) for s in res['states']}
    assert _log_lines(res, "frame_id 'map' is not the odometry frame 'odom'") == 1
    _bounded(res)
    assert _tracks_at_the_end(res), _summary(res)


def test_odometry_stamped_zero_is_rejected_not_tracked(ros_domain: int) -> None:
    res = _run_zero(ros_domain)
    assert res['returncode'] == 0, res['log']
    statuses = {int(s['status']) for s in res['states']}
    assert 0 not in statuses and 4 in statuses, statuses
    assert not [c for c in res['cmds'] if c[0] != 0.0 or c[1] != 0.0]
    assert res['states'][-1]['rejected'] >= 300, _summary(res)
    assert _log_lines(res, 'odom rejected') == 1 and _log_lines(res, 'never set') == 1


def _run_zero(domain: int) -> dict[str, Any]:
    """Odometry stamped 0 from the start, for 5 s."""
    return run_case(domain, None, run=5.0, wait_tracking=False, stamp=lambda now: 0)


def test_use_sim_time_at_run_time_is_refused_and_tracking_goes_on(ros_domain: int) -> None:
    res = run_case(ros_domain, sim_time)
    assert res['returncode'] == 0, res['log']
    r = res['robot'].sim_result
    assert not r.successful and 'use_sim_time' in r.reason and 'True' in r.reason, r
    assert len(res['active']) == 1, _summary(res)          # not restarted
    assert _tracks_at_the_end(res), _summary(res)
    _bounded(res)


CASES = {'blocked': block, 'burst': burst, 'sigstop': sigstop, 'future': future_stamp,
         'map': map_frame, 'sim_time': sim_time}


def main(argv: list[str]) -> int:
    """Print the figures of the cases named in ``argv`` (default all) against the real node."""
    import json
    names = argv or [*CASES, 'zero']
    for name in names:
        with claim_domain() as d:
            res = _run_zero(d) if name == 'zero' else run_case(d, CASES[name])
        print(json.dumps({'case': name, 'exit': res['returncode'], **_summary(res),
                          'log lines': [ln for ln in res['log'].splitlines()
                                        if 'WARN' in ln or 'ERROR' in ln][:6]}))
    return 0


if __name__ == '__main__':
    raise SystemExit(main(sys.argv[1:]))


def test_lockstep_rejects_a_far_future_stamp_and_a_frame_and_stays_the_offline_run(
        ros_domain: int) -> None:
    """A lockstep run with two bad odometry messages injected mid-run equals the offline one."""
    import numpy as np
    from nav_msgs.msg import Odometry
    from ros_helpers import stop_node, wait_for_controller
    from smc_tracker.core.model import yaw_roundtrip
    from smc_tracker.core.simulate import RunSpec, simulate
    from smc_tracker.params import load_config
    from smc_tracker.wire import decode
    from std_msgs.msg import Float64MultiArray
    duration, dt = 3.0, 0.01
    k_steps = int(round(duration / dt))
    i_status = ifc.CONTROLLER_STATE_FIELDS.index('status')
    common = {'lockstep': True, 'use_sim_time': True}
    procs = [start_node(CONTROLLER, CONFIG, ros_domain, extra_params=common),
             start_node('smc_tracker.ros.reference_node', CONFIG, ros_domain,
                        extra_params={**common, 'duration': duration})]
    try:
        with TestGraph(ros_domain) as g:
            states = g.subscribe('controller_state', Float64MultiArray)
            odom = g.subscribe('odom', Odometry)
            assert wait_for_controller(g, 30.0)
            procs.append(start_node(
                'smc_tracker.ros.robot_node', CONFIG, ros_domain,
                extra_params={**common, 'publish_clock': True, 'max_duration': duration,
                              'lockstep_subscribers': 3}))
            assert wait_for(lambda: len(odom) >= 100, 60.0, g.spin_once)
            pub = g.node.create_publisher(Odometry, 'odom', 10)
            bad = Odometry()
            bad.header.frame_id, bad.pose.pose.orientation.w = 'odom', 1.0
            bad.header.stamp.sec = 2 ** 31 - 1          # 2038
            pub.publish(bad)
            # within stamp_tolerance of the last stamp (not a resend, not too far): the frame
            later = decode.time_to_ns(odom[-1].header.stamp) + NS // 2
            bad.header.stamp.sec, bad.header.stamp.nanosec = divmod(later, NS)
            bad.header.frame_id = 'map'
            pub.publish(bad)
            wait_for(lambda: sum(m.data[i_status] == 0.0 for m in states) >= k_steps, 60.0,
                     g.spin_once)
            g.spin_for(0.3)
    finally:
        outs = []
        for p in procs:
            stop_node(p)
            outs.append(p.communicate()[0])
    for p, out in zip(procs, outs):
        assert p.returncode == 0, out
    rows = [decode.controller_state_from_msg(m) for m in states
            if m.data[i_status] == float(ifc.STATUS_TRACKING)]
    assert len(rows) >= k_steps
    assert int(decode.controller_state_from_msg(states[-1])['rejected']) == 2
    assert 1 <= sum('odom rejected' in ln for ln in outs[0].splitlines()) <= 2
    cfg = load_config(CONFIG)

    class QuatReference:
        def __init__(self, traj: Any) -> None:
            self.traj, self.duration = traj, traj.duration

        def sample(self, t: float) -> Any:
            r = self.traj.sample(t)
            return r._replace(theta=yaw_roundtrip(r.theta))

    spec = RunSpec(cfg.controller, cfg.initial_pose, cfg.initial_velocity, cfg.disturbance)
    off = simulate(QuatReference(cfg.trajectory), [spec], duration, dt, backend='scalar',
                   yaw_through_quaternion=True)
    s1 = np.array([r['s1'] for r in rows[:k_steps]])
    assert np.max(np.abs(s1 - off.signals['s1'][0])) <= 1e-6
