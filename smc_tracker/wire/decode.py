"""
Message-shaped objects -> core records: the one decoder of received messages.

A message here is anything with the fields of the ROS message: an rclpy
message, a message deserialized by ``rosbags`` (whose sequences of numbers
are numpy arrays), or a plain stand-in. Nothing here imports rclpy or a
message package, so the nodes and the bag reader decode a trajectory point,
an odometry or a plan with the same code and get the same records.

Times travel as integer nanoseconds (``builtin_interfaces/Time`` is sec +
nanosec) so that a stamp can be a dictionary key; the yaw comes out of the
quaternion with :func:`~smc_tracker.core.model.quat_to_yaw`, the conversion
the offline lockstep twin applies. Received fields are checked
(:mod:`smc_tracker.ros.safety`): a non-finite or absurd field, a non-unit
quaternion or a negative stamp raises
:class:`~smc_tracker.ros.safety.InputError` (a trajectory's points:
:class:`~smc_tracker.core.trajectory.TrajectoryError` naming the point).
"""

from __future__ import annotations

import math
from typing import Any, Sequence

from smc_tracker.core.model import quat_to_yaw
from smc_tracker.core.references import Reference
from smc_tracker.core.trajectory import SampledTrajectory, TrajectoryError
from smc_tracker.interface import BRAKE_LABEL, NS, ns_to_sec, STAMP_LABEL
from smc_tracker.ros import safety
from smc_tracker.ros.safety import InputError

__all__ = [
    'time_to_ns', 'duration_to_ns', 'frame_of', 'odom_to_state', 'point_to_reference',
    'trajectory_references', 'msg_to_reference', 'msg_to_trajectory', 'path_to_poses',
    'msg_to_torques', 'stamp_of_labels', 'command_stamp', 'command_brake', 'twist_to_velocity',
    'controller_state_from_msg',
]


def time_to_ns(stamp: Any) -> int:
    """``builtin_interfaces/Time`` -> integer nanoseconds."""
    return int(stamp.sec) * NS + int(stamp.nanosec)


def duration_to_ns(d: Any) -> int:
    """``builtin_interfaces/Duration`` -> integer nanoseconds."""
    return int(d.sec) * NS + int(d.nanosec)


def frame_of(msg: Any) -> str:
    """``header.frame_id`` of a stamped message."""
    return str(msg.header.frame_id)


def odom_to_state(msg: Any) -> tuple[int, tuple[float, float, float, float, float]]:
    """
    ``nav_msgs/Odometry`` -> (stamp [ns], (x, y, theta, v, w)); yaw from the quaternion.

    Every field is checked (:func:`smc_tracker.ros.safety.check_odometry`);
    a bad one raises :class:`~smc_tracker.ros.safety.InputError`.
    """
    p = msg.pose.pose.position
    q = msg.pose.pose.orientation
    tw = msg.twist.twist
    stamp = time_to_ns(msg.header.stamp)
    safety.check_odometry(stamp, (p.x, p.y, p.z), (q.x, q.y, q.z, q.w),
                          (tw.linear.x, tw.linear.y, tw.linear.z),
                          (tw.angular.x, tw.angular.y, tw.angular.z),
                          list(msg.pose.covariance) + list(msg.twist.covariance))
    th = quat_to_yaw(q.x, q.y, q.z, q.w)
    return stamp, (p.x, p.y, th, tw.linear.x, tw.angular.z)


def point_to_reference(pt: Any, check_stamp_ns: int | None = None,
                       prev_theta: float | None = None) -> Reference | None:
    """
    One ``MultiDOFJointTrajectoryPoint`` -> Reference; None when it has no transform.

    The first transform is the pose, the first velocity (v_r, w_r) and the
    first acceleration (dv_r/dt, dw_r/dt); missing ones count as zero.
    ``Reference.t`` is ``time_from_start`` [s]. With ``check_stamp_ns`` (the
    message's stamp) every field is checked first
    (:func:`smc_tracker.ros.safety.check_reference`; InputError). With
    ``prev_theta`` the yaw is the one nearest to it (unwrapped).
    """
    if not len(pt.transforms):
        return None
    tf = pt.transforms[0]
    q = tf.rotation
    tr = tf.translation
    v = w = a = al = 0.0
    if len(pt.velocities):
        v, w = pt.velocities[0].linear.x, pt.velocities[0].angular.z
    if len(pt.accelerations):
        a, al = pt.accelerations[0].linear.x, pt.accelerations[0].angular.z
    t = ns_to_sec(duration_to_ns(pt.time_from_start))
    if check_stamp_ns is not None:
        safety.check_reference(check_stamp_ns, t, (tr.x, tr.y, tr.z), (q.x, q.y, q.z, q.w),
                               (v, w), (a, al))
    th = quat_to_yaw(q.x, q.y, q.z, q.w)
    if prev_theta is not None:
        th = prev_theta + math.remainder(th - prev_theta, 2.0 * math.pi)
    return Reference(t, tr.x, tr.y, th, v, w, a, al)


def trajectory_references(msg: Any, check: bool = True) -> list[Reference]:
    """
    Every point of a ``MultiDOFJointTrajectory`` -> References, headings unwrapped.

    Each point's yaw is the nearest to its predecessor's, so interpolation
    never turns the long way round. A point without a transform raises
    :class:`~smc_tracker.core.trajectory.TrajectoryError` naming it; with
    ``check`` every field of every point is checked too (TrajectoryError
    naming the point and the field).
    """
    stamp = max(time_to_ns(msg.header.stamp), 0) if check else None
    refs: list[Reference] = []
    prev: float | None = None
    for i, pt in enumerate(msg.points):
        try:
            r = point_to_reference(pt, stamp, prev)
        except InputError as exc:
            text = f'trajectory points[{i}]: {exc}'.replace('reference.', '')
            raise TrajectoryError(text) from None
        if r is None:
            text = f'trajectory points[{i}].transforms is empty: each point needs a pose'
            raise TrajectoryError(text)
        prev = r.theta
        refs.append(r)
    return refs


def msg_to_reference(msg: Any) -> tuple[int, Reference]:
    """
    One-point ``MultiDOFJointTrajectory`` -> (stamp [ns], Reference).

    ``Reference.t`` is ``time_from_start`` [s]; missing velocities or
    accelerations count as zero. Every field is checked
    (:func:`smc_tracker.ros.safety.check_reference`): a bad one raises
    :class:`~smc_tracker.ros.safety.InputError`.
    """
    stamp = time_to_ns(msg.header.stamp)
    ref = point_to_reference(msg.points[0], stamp) if len(msg.points) else None
    if ref is None:
        text = 'reference message needs one point with one transform'
        raise InputError(text)
    return stamp, ref


def msg_to_trajectory(msg: Any, max_points: int = 0) -> tuple[int, str, SampledTrajectory]:
    """
    ``MultiDOFJointTrajectory`` -> (start stamp [ns], frame_id, trajectory).

    Every point is checked: a point without a transform, a non-finite or
    absurd value, a non-unit quaternion, a ``time_from_start`` that does not
    increase, no points, or more than ``max_points`` (0 = any number) raise
    :class:`~smc_tracker.core.trajectory.TrajectoryError` naming the point
    and the field. Headings are unwrapped along the trajectory
    (:func:`trajectory_references`).
    """
    stamp = time_to_ns(msg.header.stamp)
    n = len(msg.points)
    if n == 0:
        text = 'trajectory is empty: no points'
        raise TrajectoryError(text)
    if max_points > 0 and n > max_points:
        text = f'trajectory has {n} points, more than max_trajectory_points = {max_points}'
        raise TrajectoryError(text)
    refs = trajectory_references(msg)
    return stamp, frame_of(msg), SampledTrajectory.from_points(refs, max_points)


def path_to_poses(msg: Any) -> tuple[int, str, list[tuple[float, float, float]]]:
    """
    ``nav_msgs/Path`` -> (stamp [ns], frame_id, [(x [m], y [m], yaw [rad]), ...]).

    A pose with a non-finite value or a non-unit quaternion raises
    :class:`~smc_tracker.core.trajectory.TrajectoryError` naming it; a zero
    quaternion (no orientation given, as some tools send) gives yaw NaN,
    meaning "no heading: take the direction of travel".
    """
    out = []
    for i, ps in enumerate(msg.poses):
        p, q = ps.pose.position, ps.pose.orientation
        vals = (p.x, p.y, q.x, q.y, q.z, q.w)
        if not all(math.isfinite(c) for c in vals):
            text = f'plan poses[{i}] = {vals!r} holds a non-finite value'
            raise TrajectoryError(text)
        n = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
        if n == 0.0:
            yaw = math.nan
        elif abs(n - 1.0) > safety.DEFAULT_BOUNDS.quat_tol:
            text = f'plan poses[{i}].orientation has norm {n!r}; valid: a unit quaternion'
            raise TrajectoryError(text)
        else:
            yaw = quat_to_yaw(q.x, q.y, q.z, q.w)
        out.append((float(p.x), float(p.y), yaw))
    return time_to_ns(msg.header.stamp), frame_of(msg), out


def msg_to_torques(msg: Any, joint_order: Sequence[str] = ('right', 'left')
                   ) -> tuple[float, float]:
    """``Float64MultiArray`` in ``joint_order`` -> (tau_R, tau_L) [N m]."""
    if len(msg.data) != 2:
        text = f'wheel_torques must hold 2 values, got {len(msg.data)}'
        raise InputError(text)
    by = dict(zip(joint_order, (float(msg.data[0]), float(msg.data[1]))))
    return by['right'], by['left']


def stamp_of_labels(labels: Sequence[str]) -> int | None:
    """Return the stamp [ns] of the first ``stamp_ns:<int>`` label; None: none, or not an int."""
    for label in labels:
        if label.startswith(STAMP_LABEL):
            try:
                return int(label[len(STAMP_LABEL):])
            except ValueError:
                return None
    return None


def command_stamp(msg: Any) -> int | None:
    """
    Odometry stamp [ns] a command answers, or None.

    A torque command (a ``layout``) carries it in a ``stamp_ns:<int>``
    dimension, a ``TwistStamped`` in its header; a ``Twist`` has none.
    """
    if hasattr(msg, 'layout'):
        return stamp_of_labels([d.label for d in msg.layout.dim])
    if hasattr(msg, 'header'):
        return time_to_ns(msg.header.stamp)
    return None


def command_brake(msg: Any) -> bool:
    """Say whether a torque command asks for the brakes (a ``brake`` layout dimension)."""
    if hasattr(msg, 'layout'):
        return any(d.label == BRAKE_LABEL for d in msg.layout.dim)
    return False


def twist_to_velocity(msg: Any) -> tuple[float, float]:
    """``Twist`` or ``TwistStamped`` -> (v [m/s], w [rad/s])."""
    tw = msg.twist if hasattr(msg, 'twist') else msg
    return float(tw.linear.x), float(tw.angular.z)


def controller_state_from_msg(msg: Any) -> dict[str, float]:
    """``controller_state`` -> {field: value}, using the labels the message carries."""
    if not len(msg.layout.dim):
        text = 'controller_state needs layout.dim[0].label with the field names'
        raise InputError(text)
    names = msg.layout.dim[0].label.split(',')
    if len(names) != len(msg.data):
        text = f'controller_state has {len(names)} labels but {len(msg.data)} values'
        raise InputError(text)
    return dict(zip(names, (float(v) for v in msg.data)))
