"""
A received message's serialized bytes -> core records: the fast path, else rclpy.

A raw subscription hands a node the message's bytes. They are read by the
CDR fast path (:mod:`smc_tracker.wire.cdr`); bytes in another encoding, or
that do not parse, are deserialized by rclpy and decoded by
:mod:`smc_tracker.wire.decode`, so both ways give the same records and every
check and error text is the decoder's.
"""

from __future__ import annotations

from typing import Any, Sequence

from nav_msgs.msg import Odometry
from smc_tracker.interface import WHEEL_TORQUES
from smc_tracker.ros.safety import InputError
from smc_tracker.wire import cdr, decode
from std_msgs.msg import Float64MultiArray

__all__ = ['odom_from_cdr', 'torques_from_cdr']


def _deserialize(raw: bytes, msg_type: type, what: str) -> Any:
    """Deserialize ``raw`` with rclpy; InputError naming ``what`` if it does not."""
    from rclpy.serialization import deserialize_message
    try:
        return deserialize_message(raw, msg_type)
    except Exception as exc:  # noqa: BLE001 (any failure of the C conversion)
        text = f'{what} does not deserialize: {exc}'
        raise InputError(text) from None


def odom_from_cdr(raw: bytes) -> tuple[int, tuple[float, float, float, float, float], str]:
    """
    Read serialized ``nav_msgs/Odometry``: (stamp [ns], (x, y, theta, v, w), frame_id).

    The result and the checks of :func:`~smc_tracker.wire.decode.odom_to_state`
    (InputError); bytes that do not deserialize raise InputError too.
    """
    got = cdr.parse_odom(raw)
    if got is not None:
        return got
    msg = _deserialize(raw, Odometry, 'odometry')
    stamp, state = decode.odom_to_state(msg)
    return stamp, state, decode.frame_of(msg)


def torques_from_cdr(raw: bytes, joint_order: Sequence[str] = ('right', 'left')
                     ) -> tuple[tuple[float, float], int | None, bool]:
    """
    Read serialized ``wheel_torques``: ((tau_R, tau_L), answered stamp or None, brake).

    :func:`~smc_tracker.wire.decode.msg_to_torques`, ``command_stamp`` and
    ``command_brake`` on the bytes (ValueError as ``msg_to_torques``; bytes
    that do not deserialize raise InputError).
    """
    got = cdr.parse_torques(raw, joint_order)
    if got is not None:
        return got
    msg = _deserialize(raw, Float64MultiArray, WHEEL_TORQUES)
    return (decode.msg_to_torques(msg, joint_order), decode.command_stamp(msg),
            decode.command_brake(msg))
