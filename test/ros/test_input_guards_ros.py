"""
The real smc_controller against inputs that used to wind it up, lock it out or send it sprinting.

The logic of each guard is checked on the rclpy-free loop with injected clocks
(``test/unit/ros/test_input_guards.py``); here the node over DDS, as its own
process (cmd_vel mode, TwistStamped) on a claimed domain, with the test
process as the robot: an ideal unicycle in the probe node (its own stamps,
frame and timer, no package code) on a 1 m/s circle (radius 2 m) sent on
``trajectory`` once.

- a robot blocked while tracking, on simulated time (lockstep: odometry k
  stamped k dt, the next one once the command answering it arrived): the
  command from the measured speed stays small, one log line each way,
  tracking afterwards;
- on the wall clock, where the guard is about it (the robot publishes at
  100 Hz on its own timer and drops a command older than 0.3 s): a burst of
  10,000 odometry messages, the controller stopped with SIGSTOP for 2 s,
  odometry stamped 0 from the start, ``use_sim_time`` set true at run time
  (the guards' timing on injected clocks is the unit test's; here what a
  loaded machine cannot change: the bound, the statuses, the re-timings each
  with its log line, the refusal);
- a far-future stamp and a frame switch injected into a lockstep run, which
  still equals the offline simulation.

The wall-clock cases assert only counts and one-sided bounds: no command above
the reference speed plus ``catch_up_margin`` (1 + 1 m/s), the statuses seen,
the number of log lines, the trajectory announced again (or not); each waits,
with a time-out that only detects a hang, for its fault to be taken and for
tracking (a streak of rows) after it. ``python test/ros/test_input_guards_ros.py``
prints the figures of every case (max command, bound, statuses, rejections).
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
PERIOD = 0.01        # [s] odometry period of the probe robot
CMD_TIMEOUT = 0.3    # [s] the probe robot drops an older command (wall clock)
BEFORE = 100         # tracking rows before a fault
AFTER = 50           # tracking rows in a row that show tracking after it
HANG = 60.0          # [s] a wait longer than this is a hang


def _circle_msg() -> Any:
    from smc_tracker.core.references import Circle
    from smc_tracker.core.trajectory import from_reference
    from smc_tracker.wire import encode
    return encode.trajectory_to_msg(from_reference(Circle(speed=SPEED, duration=60.0), 60.0,
                                                   0.05), 0, 'odom')


def _odometry(odom_type: Any, s: list[float], stamp: int, frame: str = 'odom',
              offset: float = 0.0) -> Any:
    """Return the odometry message of the unicycle state ``s`` at ``stamp`` [ns]."""
    m = odom_type()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp, NS)
    m.header.frame_id = frame
    m.child_frame_id = 'base_link'
    x, y, th, v, w = s
    m.pose.pose.position.x = x + offset
    m.pose.pose.position.y = y
    m.pose.pose.orientation.z, m.pose.pose.orientation.w = math.sin(th / 2), math.cos(th / 2)
    m.twist.twist.linear.x, m.twist.twist.angular.z = v, w
    return m


def _arc(s: list[float], v: float, w: float, tau: float) -> None:
    """Move ``s`` (x, y, theta, v, w) along the arc of (v, w) for ``tau`` [s]."""
    x, y, th = s[0], s[1], s[2]
    if abs(w) < 1e-9:
        x, y = x + v * tau * math.cos(th), y + v * tau * math.sin(th)
    else:
        x += v / w * (math.sin(th + w * tau) - math.sin(th))
        y -= v / w * (math.cos(th + w * tau) - math.cos(th))
    s[:] = [x, y, th + w * tau, v, w]


class ProbeRobot:
    """An ideal unicycle on the probe node at 100 Hz (wall clock); ``stamp`` as the case sets."""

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
        self.stamp: Callable[[int], int] = lambda now: now
        self.cmds: list[tuple[float, float, int, float]] = []   # v, w, stamp [ns], rx [s]
        self.published = 0
        self.last: int | None = None
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pub = g.node.create_publisher(Odometry, 'odom', qos)
        g.node.create_subscription(TwistStamped, 'cmd_vel', self._on_cmd,
                                   QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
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
        return _odometry(self.Odometry, self.s, stamp)

    def tick(self) -> None:
        """Move along the arc of the command in force for the measured time; publish."""
        now = self.now()
        if self.cmd_wall is None or time.monotonic() - self.cmd_wall > CMD_TIMEOUT:
            self.cmd = (0.0, 0.0)
        if self.last is not None:
            _arc(self.s, *self.cmd, (now - self.last) / NS)
        self.last = now
        self.pub.publish(self.message(self.stamp(now)))
        self.published += 1


def _streak(rows: list[dict[str, float]], n: int = AFTER) -> bool:
    """Say whether the last ``n`` rows are all tracking (status 0)."""
    return len(rows) >= n and all(r['status'] == 0.0 for r in rows[-n:])


def run_case(domain: int, fault: Callable[[TestGraph, ProbeRobot, Any], None] | None,
             done: Callable[[dict[str, Any]], bool] | None = None, wait_tracking: bool = True,
             stamp: Callable[[int], int] | None = None) -> dict[str, Any]:
    """
    Run the controller with the wall-clock probe robot; ``fault`` after BEFORE tracking rows.

    The run ends once ``done(out)`` holds (default: AFTER tracking rows in a row
    after the fault), with ``out['after']`` the rows heard since the fault;
    ``stamp`` maps the probe's clock [ns] to the odometry stamps (default: the clock).
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from smc_tracker.wire import decode
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import MultiDOFJointTrajectory
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    proc = start_node(CONTROLLER, CONFIG, domain,
                      extra_params={'output_mode': 'cmd_vel', 'cmd_vel_type': 'stamped'})
    out: dict[str, Any] = {}
    try:
        with TestGraph(domain) as g:
            states: list[dict[str, float]] = []
            g.node.create_subscription(
                Float64MultiArray, 'controller_state',
                lambda m: states.append(decode.controller_state_from_msg(m)),
                QoSProfile(depth=1000))
            diags = g.subscribe('/diagnostics', DiagnosticArray)
            active = g.subscribe('active_trajectory', MultiDOFJointTrajectory, latched)
            robot = ProbeRobot(g)
            if stamp is not None:
                robot.stamp = stamp
            tpub = g.node.create_publisher(MultiDOFJointTrajectory, 'trajectory', latched)
            tpub.publish(_circle_msg())
            if wait_tracking:
                assert wait_for(lambda: len(active) > 0
                                and sum(r['status'] == 0.0 for r in states) >= BEFORE,
                                HANG, g.spin_once), 'no tracking'
            n0 = len(states)
            out.update(fault_rx=time.time(), robot=robot, active=active)
            if fault is not None:
                fault(g, robot, proc)

            def finished() -> bool:
                out['after'] = states[n0:]
                return done(out) if done is not None else _streak(out['after'])
            out['done'] = wait_for(finished, HANG, g.spin_once)
            out.update(cmds=list(robot.cmds), published=robot.published, states=list(states),
                       active=[decode.msg_to_trajectory(m)[0] for m in active],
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
            'odometry published': res['published'], 'ended': res['done']}


def _log_lines(res: dict[str, Any], text: str) -> int:
    """Count the controller's log lines holding ``text``."""
    return sum(text in line for line in res['log'].splitlines())


def _bounded(res: dict[str, Any]) -> None:
    top = max(abs(c[0]) for c in res['cmds'])
    assert top <= SPEED + MARGIN + 1e-9, _summary(res)


# the wall-clock faults --------------------------------------------------------------------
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


def sim_time(g: TestGraph, robot: ProbeRobot, proc: Any) -> None:
    """Set use_sim_time true on the running controller; read it back."""
    from rclpy.parameter import Parameter
    robot.sim_result = g.set_parameters(   # type: ignore[attr-defined]
        'smc_controller', [Parameter('use_sim_time', value=True)], timeout=HANG)[0]
    robot.sim_after = g.get_parameters(   # type: ignore[attr-defined]
        'smc_controller', ['use_sim_time'], timeout=HANG)


def _re_timed(res: dict[str, Any]) -> bool:
    """Say whether the stalled controller announced the trajectory again and tracks after."""
    return len(res['active']) >= 2 and _streak(res['after'])


def _zero_rejected(res: dict[str, Any]) -> bool:
    return bool(res['after']) and res['after'][-1]['rejected'] >= BEFORE


# the tests --------------------------------------------------------------------------------
@pytest.mark.load_tolerant   # counts and one-sided bounds
def test_a_burst_of_odometry_does_not_wind_up_the_command(ros_domain: int) -> None:
    res = run_case(ros_domain, burst)
    assert res['returncode'] == 0, res['log']
    assert res['done'], _summary(res)          # tracking again after the burst
    _bounded(res)


@pytest.mark.load_tolerant   # counts and one-sided bounds
def test_a_stalled_controller_retimes_the_trajectory_and_does_not_sprint(
        ros_domain: int) -> None:
    res = run_case(ros_domain, sigstop, _re_timed)
    assert res['returncode'] == 0, res['log']
    assert res['done'], _summary(res)
    _bounded(res)
    # announced again, its start moved by at least the stall (2 s) in all (one-sided: a
    # loaded machine may stall the controller again, each further gap re-times it once
    # more; a probe starved in the stall splits it: the odometry the controller takes on
    # resuming has gaps of its own)
    starts = res['active']
    assert len(starts) >= 2 and starts[-1] - starts[0] >= 1.5 * NS, starts
    assert all(b > a for a, b in zip(starts, starts[1:])), starts
    # one line per re-timing; the latched announcement keeps the last, so a re-timing close
    # behind another may not be heard
    assert _log_lines(res, 're-timed by') >= len(starts) - 1, res['log']


@pytest.mark.load_tolerant   # counts and one-sided bounds
def test_odometry_stamped_zero_is_rejected_not_tracked(ros_domain: int) -> None:
    res = _run_zero(ros_domain)
    assert res['returncode'] == 0, res['log']
    assert res['done'], _summary(res)
    statuses = {int(s['status']) for s in res['states']}
    assert 0 not in statuses and 4 in statuses, statuses
    assert not [c for c in res['cmds'] if c[0] != 0.0 or c[1] != 0.0]
    assert _log_lines(res, 'odom rejected') == 1 and _log_lines(res, 'never set') == 1


def _run_zero(domain: int) -> dict[str, Any]:
    """Odometry stamped 0 from the start, until BEFORE of it were rejected."""
    return run_case(domain, None, _zero_rejected, wait_tracking=False, stamp=lambda now: 0)


@pytest.mark.load_tolerant   # counts and one-sided bounds
def test_use_sim_time_at_run_time_is_refused_and_tracking_goes_on(ros_domain: int) -> None:
    res = run_case(ros_domain, sim_time)
    assert res['returncode'] == 0, res['log']
    assert res['done'], _summary(res)           # tracking after the refusal
    r = res['robot'].sim_result
    assert not r.successful and 'use_sim_time' in r.reason and 'True' in r.reason, r
    assert res['robot'].sim_after == [False]
    # not restarted: on sim time without /clock the trajectory would start again at 0; an
    # announcement after the first is a re-timing (a gap of a loaded machine), its start
    # later, one log line each
    starts = res['active']
    assert starts and all(b > a for a, b in zip(starts, starts[1:])), _summary(res)
    assert _log_lines(res, 're-timed by') >= len(starts) - 1, res['log']
    _bounded(res)


# a blocked robot, on simulated time ------------------------------------------------------
BLOCK = 200          # lockstep steps (2 s) of the block at least
BLOCK_AT = 300       # lockstep step of the block's start


class LockstepRobot:
    """
    The probe as a lockstep robot: odometry k stamped k dt, k + 1 once a command answered k.

    ``blocked``: the pose stays, the odometry says v = w = 0. An odometry left
    unanswered for 1 s is sent again (as the package's robot does).
    """

    def __init__(self, g: TestGraph) -> None:
        """Create the odometry publisher and the cmd_vel subscription."""
        from geometry_msgs.msg import TwistStamped
        from nav_msgs.msg import Odometry
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        self.g = g
        self.Odometry = Odometry
        self.s = [2.0, 0.0, math.pi / 2, 0.0, 0.0]
        self.k = 0
        self.blocked = False
        self.answer: tuple[float, float] | None = None
        self.cmds: list[tuple[float, float, int]] = []     # v, w, stamp answered [ns]
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.pub = g.node.create_publisher(Odometry, 'odom', qos)
        g.node.create_subscription(TwistStamped, 'cmd_vel', self._on_cmd, qos)

    def _on_cmd(self, msg: Any) -> None:
        v, w = float(msg.twist.linear.x), float(msg.twist.angular.z)
        stamp = msg.header.stamp.sec * NS + msg.header.stamp.nanosec
        self.cmds.append((v, w, stamp))
        if stamp == self.k * int(PERIOD * NS):
            self.answer = (v, w)

    def step(self) -> None:
        """Publish odometry k, wait for the command answering it, drive it over dt."""
        msg = _odometry(self.Odometry, self.s, self.k * int(PERIOD * NS))
        self.answer = None
        end = time.monotonic() + HANG
        while self.answer is None:
            self.pub.publish(msg)
            wait_for(lambda: self.answer is not None, 1.0, self.g.spin_once)
            assert time.monotonic() < end, f'odometry {self.k} unanswered'
        if self.blocked:
            self.s[3] = self.s[4] = 0.0
        else:
            _arc(self.s, *self.answer, PERIOD)
        self.k += 1


@pytest.mark.load_tolerant   # lockstep: stamps, counts, log lines
def test_a_blocked_robot_does_not_wind_up_the_command_and_is_reported(
        ros_domain: int) -> None:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from ros_helpers import wait_for_controller
    from smc_tracker.wire import decode
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import MultiDOFJointTrajectory
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    proc = start_node(CONTROLLER, CONFIG, ros_domain,
                      extra_params={'output_mode': 'cmd_vel', 'cmd_vel_type': 'stamped',
                                    'lockstep': True, 'dt': PERIOD,
                                    'lockstep_state_subscribers': 1})
    try:
        with TestGraph(ros_domain) as g:
            states = g.subscribe('controller_state', Float64MultiArray)
            robot = LockstepRobot(g)
            tpub = g.node.create_publisher(MultiDOFJointTrajectory, 'trajectory', latched)
            tpub.publish(_circle_msg())
            assert wait_for_controller(g, HANG)
            assert wait_for(lambda: robot.pub.get_subscription_count() >= 1, HANG, g.spin_once)

            while robot.k < BLOCK_AT:
                robot.step()
            robot.blocked = True
            while robot.k < BLOCK_AT + BLOCK:
                robot.step()
            freed = robot.k
            robot.blocked = False
            for _ in range(300):
                robot.step()
            i_status = ifc.CONTROLLER_STATE_FIELDS.index('status')
            assert wait_for(lambda: sum(m.data[i_status] != float(ifc.STATUS_WAITING)
                                        for m in states) >= robot.k, HANG, g.spin_once)
    finally:
        log = stop_all([proc])[0]
    assert proc.returncode == 0, log
    p_ns = int(PERIOD * NS)
    rows = [decode.controller_state_from_msg(m) for m in states]
    # from the measured speed (0): a few periods of the acceleration limit, no more
    during = [c for c in robot.cmds if (BLOCK_AT + 10) * p_ns <= c[2] < freed * p_ns]
    assert during and max(abs(c[0]) for c in during) <= 0.5, max(abs(c[0]) for c in during)
    # (the catch-up bound is the wall clock's: in lockstep a step is never late)
    lines = log.splitlines()
    assert sum('robot not following the commands' in ln for ln in lines) == 1, log
    assert sum('robot following the commands again' in ln for ln in lines) == 1, log
    # tracking again after it (the last 100 steps)
    assert all(r['status'] == 0.0 for r in rows[-100:]), rows[-100:]


@pytest.mark.load_tolerant   # a lockstep run against the offline one
def test_lockstep_rejects_a_far_future_stamp_and_a_frame_and_stays_the_offline_run(
        ros_domain: int) -> None:
    """A lockstep run with a far-future stamp mid-run equals the offline one; a frame refused."""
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
            assert wait_for_controller(g, HANG)
            # the injecting writer matched to the controller's and the reference's readers
            # before the run: a writer created mid-run may lose its first messages
            pub = g.node.create_publisher(Odometry, 'odom', 10)
            assert wait_for(lambda: pub.get_subscription_count() >= 3, HANG, g.spin_once)
            procs.append(start_node(
                'smc_tracker.ros.robot_node', CONFIG, ros_domain,
                extra_params={**common, 'publish_clock': True, 'max_duration': duration,
                              'lockstep_subscribers': 3}))
            assert wait_for(lambda: len(odom) >= 100, HANG, g.spin_once)
            bad = Odometry()
            bad.header.frame_id, bad.pose.pose.orientation.w = 'odom', 1.0
            bad.header.stamp.sec = 2 ** 31 - 1          # 2038, mid-run
            pub.publish(bad)
            wait_for(lambda: sum(m.data[i_status] == 0.0 for m in states) >= k_steps, HANG,
                     g.spin_once)
            # the frame once the run is over, within stamp_tolerance after its last stamp:
            # mid-run the robot may be ahead of what the probe heard, and a stamp the
            # controller has answered already is a resend, not judged
            robot = [m for m in odom if m.header.stamp.sec != 2 ** 31 - 1]   # not the probe's
            last = ifc.sec_to_ns(duration)               # the robot's last step (max_duration)
            bad.header.stamp.sec, bad.header.stamp.nanosec = divmod(last + NS // 2, NS)
            bad.header.frame_id = 'map'
            pub.publish(bad)
            good = robot[-1]                             # then a valid one: its row counts
            good.header.stamp.sec, good.header.stamp.nanosec = divmod(last + 6 * NS // 10, NS)
            pub.publish(good)
            i_rej = ifc.CONTROLLER_STATE_FIELDS.index('rejected')
            assert wait_for(lambda: states[-1].data[i_rej] >= 2.0, HANG, g.spin_once), \
                states[-1].data[i_rej]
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
    # one row per stamp: the first of each (a repeated first row was seen once under load)
    seen: set[float] = set()
    rows = [r for r in rows if not (r['t'] in seen or seen.add(r['t']))]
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


CASES = {'burst': burst, 'sigstop': sigstop, 'sim_time': sim_time}
DONE = {'sigstop': _re_timed}


def main(argv: list[str]) -> int:
    """Print the figures of the wall-clock cases named in ``argv`` (default all)."""
    import json
    names = argv or [*CASES, 'zero']
    for name in names:
        with claim_domain() as d:
            res = (_run_zero(d) if name == 'zero'
                   else run_case(d, CASES[name], DONE.get(name)))
        print(json.dumps({'case': name, 'exit': res['returncode'], **_summary(res),
                          'log lines': [ln for ln in res['log'].splitlines()
                                        if 'WARN' in ln or 'ERROR' in ln][:6]}))
    return 0


if __name__ == '__main__':
    raise SystemExit(main(sys.argv[1:]))
