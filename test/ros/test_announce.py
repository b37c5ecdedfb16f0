"""
``active_trajectory`` announcements cost no conversion once a trajectory is known.

A re-timed trajectory (a gap moved its start) is announced again: the
controller rewrites the header stamp of the bytes it already has (for a
received trajectory, the bytes as received), and the reference publisher
recognises its own trajectory by those bytes. Rebuilding a 20,000-point
message on every announcement held the control thread for seconds, which
itself was a gap that re-timed the trajectory again.
"""

from __future__ import annotations

from typing import Any, Iterator

import pytest
import rclpy
from rclpy.context import Context
from rclpy.serialization import deserialize_message
from smc_tracker.ros import controller_node
from smc_tracker.ros.controller_node import SmcController
from smc_tracker.wire import cdr, encode
from test_large_messages import big_trajectory_cdr
from trajectory_msgs.msg import MultiDOFJointTrajectory

pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]

NS = 1_000_000_000


@pytest.fixture
def node(ros_domain: int) -> Iterator[SmcController]:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    n = SmcController(context=ctx)
    try:
        yield n
    finally:
        n.destroy_node()
        rclpy.shutdown(context=ctx)


def _watch(node: SmcController,
           monkeypatch: pytest.MonkeyPatch) -> tuple[list[Any], list[int]]:
    """Return (what active_trajectory published, one entry per message built)."""
    sent: list[Any] = []
    monkeypatch.setattr(node.active_pub, 'publish', sent.append)
    built: list[int] = []
    real = encode.trajectory_to_msg

    def counting(*args: Any, **kw: Any) -> Any:
        built.append(1)
        return real(*args, **kw)

    monkeypatch.setattr(controller_node.encode, 'trajectory_to_msg', counting)
    return sent, built


def test_header_stamp_rewritten_in_the_bytes() -> None:
    raw = big_trajectory_cdr(3)
    out = cdr.with_header_stamp_cdr(raw, 12 * NS + 345)
    msg = deserialize_message(out, MultiDOFJointTrajectory)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 345)
    assert out[12:] == raw[12:] and len(out) == len(raw)
    with pytest.raises(ValueError, match='little-endian CDR'):
        cdr.with_header_stamp_cdr(b'\x00\x00\x00\x00' + raw[4:], 1)


def test_a_retimed_trajectory_is_announced_without_a_conversion(
        node: SmcController, monkeypatch: pytest.MonkeyPatch) -> None:
    sent, built = _watch(node, monkeypatch)
    raw = big_trajectory_cdr(500)
    node._on_trajectory_raw(raw)
    act = node.loop.trajs[-1]
    for start in (5 * NS, 7 * NS + 1):      # the start resolved, then moved by a gap
        act.start = start
        node._on_activate(act)
    assert built == []                       # the received bytes were kept
    assert [cdr.odom_stamp_cdr(b) for b in sent] == [5 * NS, 7 * NS + 1]
    assert all(b[12:] == raw[12:] for b in sent)
    # a re-announcement is not a new trajectory: the goal is not reset to false again
    assert node.tracked_traj is act


def test_a_plan_is_serialized_once_for_all_its_announcements(
        node: SmcController, monkeypatch: pytest.MonkeyPatch) -> None:
    sent, built = _watch(node, monkeypatch)
    node._on_trajectory_raw(big_trajectory_cdr(200))
    act = node.loop.trajs[-1]
    node._wires.clear()                      # as a plan: no received bytes to reuse
    for start in (NS, 2 * NS, 3 * NS):
        act.start = start
        node._on_activate(act)
    assert built == [1]
    assert [cdr.odom_stamp_cdr(b) for b in sent] == [NS, 2 * NS, 3 * NS]
