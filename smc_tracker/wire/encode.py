"""
Core records -> rclpy messages: every message a node builds.

The layouts are those of ``docs/interfaces.md``; the yaw goes into a
quaternion with :func:`~smc_tracker.core.model.yaw_to_quat`, the conversion the
offline lockstep twin applies. Every message is refused
(:class:`~smc_tracker.wire.outgoing.NonFiniteError`) if it would carry a
non-finite number, so no NaN leaves a node. The per-step messages also have
a serialized form built without rclpy (:mod:`smc_tracker.wire.cdr`), byte for
byte the serialization of the message built here.
"""

from __future__ import annotations

from typing import Sequence

from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import PoseStamped, Transform, Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
from rosgraph_msgs.msg import Clock
from smc_tracker.core.controllers import Command
from smc_tracker.core.model import yaw_to_quat
from smc_tracker.core.references import Reference
from smc_tracker.core.trajectory import SampledTrajectory
from smc_tracker.errors import OutOfRangeError
from smc_tracker.interface import CONTROLLER_STATE_FIELDS, CONTROLLER_STATE_LABEL, NS, sec_to_ns
from smc_tracker.wire.outgoing import (controller_state_data, covariances, finite,
                                       torque_layout)
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

__all__ = [
    'ns_to_time', 'ns_to_duration', 'clock_msg', 'state_to_odom', 'reference_to_msg',
    'trajectory_to_msg', 'path_msg', 'torques_to_msg', 'velocity_to_twist',
    'velocity_to_twist_stamped', 'controller_state_msg', 'stop_state_msg',
]


def ns_to_time(ns: int) -> Time:
    """Integer nanoseconds -> ``builtin_interfaces/Time``."""
    if ns < 0:
        msg = f'stamp must be >= 0 ns, got {ns!r}'
        raise OutOfRangeError(msg)
    return Time(sec=ns // NS, nanosec=ns % NS)


def ns_to_duration(ns: int) -> Duration:
    """Integer nanoseconds -> ``builtin_interfaces/Duration`` (negative allowed)."""
    sec, nsec = divmod(ns, NS)
    return Duration(sec=sec, nanosec=nsec)


def clock_msg(ns: int) -> Clock:
    """``rosgraph_msgs/Clock`` at ``ns``."""
    return Clock(clock=ns_to_time(ns))


def state_to_odom(state: Sequence[float], stamp_ns: int, frame_id: str = 'odom',
                  child_frame_id: str = 'base_link', pose_variance: float = 1e-6,
                  twist_variance: float = 1e-6) -> Odometry:
    """
    Robot state (x [m], y [m], theta [rad], v [m/s], w [rad/s]) -> ``nav_msgs/Odometry``.

    The twist is in the child (robot) frame: linear.x = v, angular.z = w. The
    covariances have ``pose_variance`` / ``twist_variance`` on the observed
    axes (x, y, yaw; vx, vy, wz) and 1e6 on the unobserved ones.
    """
    x, y, th, v, w = (float(c) for c in state)
    finite('odom state', x, y, th, v, w, pose_variance, twist_variance)
    msg = Odometry()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = x
    msg.pose.pose.position.y = y
    qx, qy, qz, qw = yaw_to_quat(th)
    q = msg.pose.pose.orientation
    q.x, q.y, q.z, q.w = qx, qy, qz, qw
    msg.twist.twist.linear.x = v
    msg.twist.twist.angular.z = w
    msg.pose.covariance, msg.twist.covariance = covariances(pose_variance, twist_variance)
    return msg


def _trajectory_point(ref: Reference, time_from_start_ns: int) -> MultiDOFJointTrajectoryPoint:
    """One reference as a trajectory point: pose, (v_r, w_r), (dv_r/dt, dw_r/dt)."""
    pt = MultiDOFJointTrajectoryPoint()
    tf = Transform()
    tf.translation.x = float(ref.x)
    tf.translation.y = float(ref.y)
    qx, qy, qz, qw = yaw_to_quat(float(ref.theta))
    tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = qx, qy, qz, qw
    vel = Twist()
    vel.linear.x = float(ref.v)
    vel.angular.z = float(ref.w)
    acc = Twist()
    acc.linear.x = float(ref.a)
    acc.angular.z = float(ref.alpha)
    pt.transforms = [tf]
    pt.velocities = [vel]
    pt.accelerations = [acc]
    pt.time_from_start = ns_to_duration(time_from_start_ns)
    return pt


def reference_to_msg(ref: Reference, stamp_ns: int, time_from_start_ns: int,
                     frame_id: str = 'odom', child_frame_id: str = 'base_link'
                     ) -> MultiDOFJointTrajectory:
    """Convert a Reference to a one-point ``MultiDOFJointTrajectory`` (docs/interfaces.md)."""
    finite('reference', *(float(c) for c in ref))
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.joint_names = [child_frame_id]
    msg.points = [_trajectory_point(ref, time_from_start_ns)]
    return msg


def trajectory_to_msg(traj: SampledTrajectory, stamp_ns: int, frame_id: str = 'odom',
                      child_frame_id: str = 'base_link') -> MultiDOFJointTrajectory:
    """
    Convert a whole trajectory to ``MultiDOFJointTrajectory`` (a point per point).

    ``stamp_ns`` is the absolute start [ns] (0 = start on receipt, the
    JointTrajectory convention "start now"; ``docs/interfaces.md``, "One
    start"); each point carries its pose, (v_r, w_r) in ``velocities``
    and (dv_r/dt, dw_r/dt) in ``accelerations``, as the one-point reference.
    """
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.joint_names = [child_frame_id]
    pts = []
    for r in traj.points:
        finite('trajectory', *(float(c) for c in r))
        pts.append(_trajectory_point(r, sec_to_ns(r.t)))
    msg.points = pts
    return msg


def path_msg(refs: Sequence[Reference], stamp_ns: int, frame_id: str = 'odom') -> Path:
    """Convert a sampled trajectory to ``nav_msgs/Path`` (pose stamps = stamp + ref.t)."""
    msg = Path()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    poses = []
    for r in refs:
        finite('reference_path', float(r.x), float(r.y), float(r.theta))
        ps = PoseStamped()
        ps.header.stamp = ns_to_time(stamp_ns + max(0, sec_to_ns(r.t)))
        ps.header.frame_id = frame_id
        ps.pose.position.x = float(r.x)
        ps.pose.position.y = float(r.y)
        qx, qy, qz, qw = yaw_to_quat(float(r.theta))
        o = ps.pose.orientation
        o.x, o.y, o.z, o.w = qx, qy, qz, qw
        poses.append(ps)
    msg.poses = poses
    return msg


def torques_to_msg(tau_r: float, tau_l: float,
                   joint_order: Sequence[str] = ('right', 'left'),
                   stamp_ns: int | None = None, brake: bool = False) -> Float64MultiArray:
    """
    Wheel torques [N m] -> ``Float64MultiArray`` in ``joint_order`` (ros2_control style).

    ``stamp_ns`` (the odometry stamp the command answers) rides in a second
    layout dimension of size 1 labelled ``stamp_ns:<int>``; consumers that read
    only ``data`` (ros2_control's forward controllers) are not affected
    (:func:`~smc_tracker.wire.outgoing.torque_layout`).
    """
    dims, data = torque_layout(tau_r, tau_l, joint_order, stamp_ns, brake)
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=size, stride=stride)
                      for label, size, stride in dims]
    msg.data = data
    return msg


def velocity_to_twist(v: float, w: float) -> Twist:
    """(v [m/s], w [rad/s]) -> ``geometry_msgs/Twist``."""
    finite('cmd_vel', float(v), float(w))
    msg = Twist()
    msg.linear.x = float(v)
    msg.angular.z = float(w)
    return msg


def velocity_to_twist_stamped(v: float, w: float, stamp_ns: int,
                              frame_id: str = 'base_link') -> TwistStamped:
    """(v [m/s], w [rad/s]) -> ``geometry_msgs/TwistStamped``."""
    msg = TwistStamped()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.twist = velocity_to_twist(v, w)
    return msg


def controller_state_msg(t: float, cmd: Command | None, status: int = 0, brake: bool = False,
                         rejected: int = 0, held: bool = False,
                         goal_reached: bool = False,
                         feedback: Sequence[float] | None = None) -> Float64MultiArray:
    """
    One control step -> ``controller_state`` (fields ``CONTROLLER_STATE_FIELDS``).

    ``cmd`` None (a period without a computed command: waiting, stale input,
    stop) gives zeros for the controller's signals (``direction`` +1).
    ``brake`` is 1.0 when the period commanded a stop, ``rejected`` the
    number of input messages rejected so far, ``held`` 1.0 when the robot is
    held at a resting reference (``mode`` 2; in cmd_vel mode the hold law's
    velocity targets are then commanded), ``goal_reached`` 1.0 once the trajectory's goal is
    reached (``ros/goal_checker.py``; cleared by a new trajectory), ``feedback``
    the tracking-feedback values and the speed limit's time scale
    (``ros/tracking_feedback.py``, ``ros/speed_limit.py``; None: zeros, scale 1).
    """
    data = controller_state_data(t, cmd, status, brake, rejected, held, goal_reached,
                                 feedback)
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=CONTROLLER_STATE_LABEL,
                                          size=len(CONTROLLER_STATE_FIELDS),
                                          stride=len(CONTROLLER_STATE_FIELDS))]
    msg.data = data
    return msg


def stop_state_msg(t: float, status: int, rejected: int = 0,
                   goal_reached: bool = False) -> Float64MultiArray:
    """``controller_state`` of a period that commanded a stop (no computed command)."""
    return controller_state_msg(t, None, status, True, rejected, goal_reached=goal_reached)
