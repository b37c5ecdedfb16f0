"""
A minimal, independent kinematic unicycle robot node for tests (no smc_tracker import).

It stands for a real client of the controller: it subscribes ``cmd_vel``
(``geometry_msgs/Twist`` or ``TwistStamped``, chosen by the constructor) and
publishes ``nav_msgs/Odometry`` on ``odom`` at ``rate`` (50 Hz by default),
with the pose in ``odom`` and the body twist of ``base_link``. The pose is
integrated exactly (arc of constant v, w) over the measured time between two
odometry messages, using the last command received; a command older than
``command_timeout`` counts as zero (the robot stops, as a drive would).

Use it in a test either in the test process::

    robot = UnicycleThread(domain_id, stamped=True)   # spins in a thread
    ...
    robot.close()

or as a process (``python test/support/independent_unicycle.py --stamped``), which
takes its domain from ``ROS_DOMAIN_ID``; :func:`start_process` builds that
command line. ``--x --y --theta`` set the initial pose, ``--rate`` the
odometry rate [Hz], ``--lockstep --subscribers N --steps N`` simulated time.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import threading
import time
from typing import Any, Sequence

__all__ = ['UnicycleRobot', 'UnicycleThread', 'start_process', 'main']


def _yaw_quat(theta: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a rotation by ``theta`` [rad] about z."""
    return 0.0, 0.0, math.sin(0.5 * theta), math.cos(0.5 * theta)


def _arc(x: float, y: float, th: float, v: float, w: float,
         tau: float) -> tuple[float, float, float]:
    """Pose after driving (v [m/s], w [rad/s]) for ``tau`` [s]: exact unicycle kinematics."""
    dth = w * tau
    if abs(dth) < 1e-6:
        mid = th + 0.5 * dth
        return x + v * tau * math.cos(mid), y + v * tau * math.sin(mid), th + dth
    r = v / w
    return (x + r * (math.sin(th + dth) - math.sin(th)),
            y - r * (math.cos(th + dth) - math.cos(th)), th + dth)


class UnicycleRobot:
    """
    The robot node, built on a given rclpy context (composition, not a Node subclass).

    ``stamped`` selects ``TwistStamped`` (True) or ``Twist`` (False) on
    ``cmd_vel``; ``rate`` [Hz] the odometry rate; ``initial`` the start pose
    (x [m], y [m], theta [rad]); ``command_timeout`` [s] (0 = never) after
    which the last command is dropped.
    """

    def __init__(self, context: Any = None, stamped: bool = True, rate: float = 50.0,
                 initial: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 command_timeout: float = 0.5, name: str = 'independent_unicycle',
                 lockstep: bool = False, subscribers: int = 1, steps: int = 0,
                 resend: float = 1.0) -> None:
        """Create the node, its publisher, its subscription and its timer."""
        import rclpy
        from geometry_msgs.msg import Twist, TwistStamped
        from nav_msgs.msg import Odometry
        from rclpy.clock import Clock, ClockType
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock as ClockMsg
        self._odom_type = Odometry
        self._clock_type = ClockMsg
        self.node = rclpy.create_node(name, context=context)
        self.stamped = stamped
        self.period = 1.0 / rate                     # [s]
        self.command_timeout = command_timeout       # [s]
        self.x, self.y, self.theta = (float(c) for c in initial)  # [m], [m], [rad]
        self.v = 0.0                                 # [m/s] the command in force
        self.w = 0.0                                 # [rad/s]
        self.cmd_wall: float | None = None           # [s] monotonic arrival of the last command
        self.commands = 0                            # commands received
        self.published = 0                           # odometry messages sent
        self.last_ns: int | None = None              # [ns] stamp of the last odometry
        self.lock = threading.Lock()
        self.lockstep = lockstep
        self.subscribers = subscribers               # lockstep: odom readers to wait for
        self.steps = steps                           # lockstep: steps to run (0 = no end)
        self.resend = resend                         # [s] lockstep: resend after this long
        self.period_ns = int(round(1e9 / rate))      # [ns] lockstep: simulated step
        self.k = -1                                  # lockstep: index of the odometry out
        self.sent_wall = 0.0                         # [s] monotonic send of odometry k
        self.resent = 0                              # lockstep: odometry messages resent
        # lockstep: every step's odometry kept until each reader acknowledged it (a slow
        # probe misses none; on the wall clock 10 is plenty)
        depth = (steps + 1 if steps else 1000) if lockstep else 10
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
        self.pub = self.node.create_publisher(Odometry, 'odom', qos)
        self.clock_pub = (self.node.create_publisher(ClockMsg, '/clock', qos)
                          if lockstep else None)
        self.node.create_subscription(TwistStamped if stamped else Twist, 'cmd_vel',
                                      self._on_cmd, qos)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.timer = self.node.create_timer(0.02 if lockstep else self.period,
                                            self._poll if lockstep else self._tick,
                                            clock=steady)

    def _on_cmd(self, msg: Any) -> None:
        tw = msg.twist if self.stamped else msg
        v, w = float(tw.linear.x), float(tw.angular.z)
        if not (math.isfinite(v) and math.isfinite(w)):
            return
        if self.lockstep:
            self._answered(msg, v, w)
            return
        with self.lock:
            self.v, self.w = v, w
            self.cmd_wall = time.monotonic()
            self.commands += 1

    def _answered(self, msg: Any, v: float, w: float) -> None:
        """Lockstep: drive (v, w) over one step once it answers odometry k."""
        self.commands += 1
        if self.k < 0 or (self.steps and self.k >= self.steps):
            return
        if self.stamped:
            answers = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            if answers != self.k * self.period_ns:
                return
        elif self.commands != self.k + 1:
            return
        with self.lock:
            self.v, self.w = v, w
            self.x, self.y, self.theta = _arc(self.x, self.y, self.theta, v, w,
                                              self.period_ns * 1e-9)
        self._publish_step(self.k + 1)

    def _poll(self) -> None:
        """Lockstep: start once ``odom`` has its readers; resend an unanswered odometry."""
        if self.k < 0:
            if self.pub.get_subscription_count() >= self.subscribers:
                self._publish_step(0)
        elif (self.resend > 0.0 and time.monotonic() - self.sent_wall > self.resend
              and not (self.steps and self.k >= self.steps)):
            self.resent += 1
            self._publish_step(self.k)

    def _publish_step(self, k: int) -> None:
        """Lockstep: publish /clock and the odometry of t_k = k / rate."""
        now = k * self.period_ns
        self.k = k
        self.sent_wall = time.monotonic()
        clock = self._clock_type()
        clock.clock.sec, clock.clock.nanosec = now // 1_000_000_000, now % 1_000_000_000
        assert self.clock_pub is not None
        self.clock_pub.publish(clock)
        self._publish_odom(now)

    def _tick(self) -> None:
        now = self.node.get_clock().now().nanoseconds   # [ns]
        with self.lock:
            if (self.command_timeout > 0.0 and self.cmd_wall is not None
                    and time.monotonic() - self.cmd_wall > self.command_timeout):
                self.v = self.w = 0.0
            if self.last_ns is not None:
                tau = (now - self.last_ns) * 1e-9       # [s] measured step
                self.x, self.y, self.theta = _arc(self.x, self.y, self.theta, self.v,
                                                  self.w, tau)
            self.last_ns = now
        self._publish_odom(now)

    def _publish_odom(self, now: int) -> None:
        """Publish the pose and the command in force as the odometry of stamp ``now`` [ns]."""
        with self.lock:
            x, y, th, v, w = self.x, self.y, self.theta, self.v, self.w
        msg = self._odom_type()
        msg.header.stamp.sec = now // 1_000_000_000
        msg.header.stamp.nanosec = now % 1_000_000_000
        msg.header.frame_id = 'odom'
        msg.child_frame_id = 'base_link'
        msg.pose.pose.position.x = x
        msg.pose.pose.position.y = y
        q = msg.pose.pose.orientation
        q.x, q.y, q.z, q.w = _yaw_quat(th)
        msg.twist.twist.linear.x = v
        msg.twist.twist.angular.z = w
        self.pub.publish(msg)
        self.published += 1

    def pose(self) -> tuple[float, float, float]:
        """Return the current (x [m], y [m], theta [rad])."""
        with self.lock:
            return self.x, self.y, self.theta

    def destroy(self) -> None:
        """Destroy the node."""
        self.node.destroy_node()


class UnicycleThread:
    """A :class:`UnicycleRobot` on its own context and executor, spun in a daemon thread."""

    def __init__(self, domain_id: int, **kwargs: Any) -> None:
        """Start the robot on ``domain_id`` (localhost discovery); ``kwargs`` go to the robot."""
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.robot = UnicycleRobot(self.context, **kwargs)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.robot.node)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        """Stop the thread, destroy the node and shut the context down."""
        self._stop.set()
        self.thread.join(5.0)
        self.executor.shutdown()
        self.robot.destroy()
        self.context.try_shutdown()

    def __enter__(self) -> UnicycleThread:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def start_process(env: dict[str, str], stamped: bool = True, rate: float = 50.0,
                  initial: tuple[float, float, float] = (0.0, 0.0, 0.0),
                  log_path: str | None = None, lockstep: bool = False,
                  subscribers: int = 1, steps: int = 0) -> Any:
    """Start the robot as its own process (``env`` carries ``ROS_DOMAIN_ID``)."""
    args = ['--stamped' if stamped else '--unstamped', '--rate', repr(rate),
            '--x', repr(initial[0]), '--y', repr(initial[1]), '--theta', repr(initial[2])]
    if lockstep:
        args += ['--lockstep', '--subscribers', str(subscribers), '--steps', str(steps)]
    if log_path:
        import zygote   # the launcher's side (zygote.py beside this file); the robot imports none
        if zygote.enabled():
            return zygote.ForkedNode('independent_unicycle', args, env, os.getcwd(), log_path)
    cmd = [sys.executable, os.path.abspath(__file__), *args]
    out: Any = open(log_path, 'w') if log_path else subprocess.DEVNULL  # noqa: SIM115
    return subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT,
                            start_new_session=True)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the robot until SIGINT / SIGTERM (domain from ``ROS_DOMAIN_ID``)."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    kind = ap.add_mutually_exclusive_group()
    kind.add_argument('--stamped', dest='stamped', action='store_true', default=True)
    kind.add_argument('--unstamped', dest='stamped', action='store_false')
    ap.add_argument('--rate', type=float, default=50.0, help='odometry rate [Hz]')
    ap.add_argument('--x', type=float, default=0.0, help='initial x [m]')
    ap.add_argument('--y', type=float, default=0.0, help='initial y [m]')
    ap.add_argument('--theta', type=float, default=0.0, help='initial heading [rad]')
    ap.add_argument('--lockstep', action='store_true',
                    help='simulated time: /clock, one step per answered odometry')
    ap.add_argument('--subscribers', type=int, default=1,
                    help='lockstep: odom readers to wait for before the first step')
    ap.add_argument('--steps', type=int, default=0, help='lockstep: steps to run (0 = no end)')
    a = ap.parse_args(argv)
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    robot = UnicycleRobot(None, stamped=a.stamped, rate=a.rate, initial=(a.x, a.y, a.theta),
                          lockstep=a.lockstep, subscribers=a.subscribers, steps=a.steps,
                          command_timeout=0.0 if a.lockstep else 0.5)
    ex = SingleThreadedExecutor()
    ex.add_node(robot.node)
    while not stop.is_set() and rclpy.ok():
        ex.spin_once(timeout_sec=0.05)
    ex.shutdown()
    robot.destroy()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
