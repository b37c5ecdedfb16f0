"""
Bag recorder: every message a test publisher sends is in the bag, byte for byte.

The recorder runs as its own process (``python -m smc_tracker.ros.recorder_node``)
on a private DDS domain with localhost discovery; the test publisher is an
rclpy node in an isolated context of the test process on the same domain.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Any, Iterator

from nav_msgs.msg import Odometry, Path as PathMsg
import pytest
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from ros_helpers import claim_domain
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores
from rosgraph_msgs.msg import Clock
from smc_tracker.ros.recorder_node import parse_qos, topic_specs
from std_msgs.msg import Float64MultiArray
import yaml

# needs the ROS 2 Python packages (rclpy, messages); DDS only on localhost
# reliable message counts and bag contents: they hold under any CPU load
pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]

ROOT = Path(__file__).resolve().parents[2]
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def _env(domain_id: int) -> dict[str, str]:
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONPATH'] = str(ROOT) + os.pathsep + env.get('PYTHONPATH', '')
    env['PYTHONUNBUFFERED'] = '1'
    return env


def start_recorder(bag: Path, domain_id: int, *params: str,
                   log: Path | None = None) -> subprocess.Popen:
    """Start ``bag_recorder`` writing ``bag``; ``params`` are extra ``name:=value``."""
    cmd = [sys.executable, '-m', 'smc_tracker.ros.recorder_node', '--ros-args',
           '-p', f'bag_path:={bag}']
    for p in params:
        cmd += ['-p', p]
    out = open(log or bag.with_suffix('.log'), 'w')
    return subprocess.Popen(cmd, env=_env(domain_id), stdout=out, stderr=subprocess.STDOUT)


class TestNode:
    """A publisher node in its own rclpy context on ``domain_id``."""

    __test__ = False

    def __init__(self, domain_id: int) -> None:
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node('recorder_test_pub', context=self.ctx)

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture
def pub_node(request: pytest.FixtureRequest) -> Iterator[TestNode]:
    # the parametrized id only names the case; the domain is claimed (SMC_TEST_DOMAINS)
    with claim_domain() as domain:
        node = TestNode(domain)
        yield node
        node.close()


def wait_matched(pubs: list[Any], timeout: float = 15.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if all(p.get_subscription_count() > 0 for p in pubs):
            return
        time.sleep(0.05)
    msg = f'recorder did not subscribe within {timeout} s'
    raise AssertionError(msg)


def stop(proc: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 15.0) -> int:
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        raise


def read_bag(bag: Path) -> dict[str, list[bytes]]:
    """Raw message bytes per topic, in bag order."""
    out: dict[str, list[bytes]] = {}
    with Reader(bag) as reader:
        for conn, _t, data in reader.messages():
            out.setdefault(conn.topic, []).append(bytes(data))
        for conn in reader.connections:
            out.setdefault(conn.topic, [])
    return out


CLASSES = {'/odom': Odometry, '/controller_state': Float64MultiArray, '/reference_path': PathMsg}


def decoded(topic: str, raw: list[bytes]) -> list[Any]:
    """Messages from CDR bytes (CDR padding bytes are unspecified, so compare messages)."""
    return [deserialize_message(b, CLASSES[topic]) for b in raw]


def publish_set(node: TestNode, n_odom: int, n_state: int
                ) -> tuple[dict[str, list[bytes]], list[Any]]:
    """Publish the test traffic; return the serialized messages sent, per topic."""
    nd = node.node
    tl = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    # a history for the whole set: at 500 messages/s a depth of 10 gives the writer 20 ms to
    # have each sample acknowledged, and on a slow moment of the shared machine the two
    # processes' DDS threads were not scheduled that soon (a CI run recorded 381 of 400
    # and 231 of 250, the recorder's own history being 1000): what is tested is that the
    # recorder writes what reaches it, not the test publisher's window
    p_odom = nd.create_publisher(Odometry, 'odom', max(n_odom, 10))
    p_state = nd.create_publisher(Float64MultiArray, 'controller_state', max(n_state, 10))
    p_clock = nd.create_publisher(Clock, '/clock',
                                  QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    p_path = nd.create_publisher(PathMsg, 'reference_path', tl)
    sent: dict[str, list[bytes]] = {'/odom': [], '/controller_state': [], '/reference_path': []}
    path = PathMsg()
    path.header.frame_id = 'odom'
    p_path.publish(path)   # before the recorder matched: transient local delivers it late
    sent['/reference_path'].append(serialize_message(path))
    wait_matched([p_odom, p_state, p_path])
    time.sleep(0.3)
    for i in range(max(n_odom, n_state)):
        if i < n_odom:
            m = Odometry()
            m.header.stamp.sec = i
            m.header.frame_id = 'odom'
            m.pose.pose.position.x = 0.001 * i
            m.twist.twist.angular.z = -1.0 * i
            p_odom.publish(m)
            sent['/odom'].append(serialize_message(m))
        if i < n_state:
            a = Float64MultiArray()
            a.data = [float(i), 2.0 * i, -0.5 * i]
            p_state.publish(a)
            sent['/controller_state'].append(serialize_message(a))
        time.sleep(0.002)
    return sent, [p_odom, p_state, p_clock, p_path]


def test_parse_qos_and_specs() -> None:
    assert parse_qos('reliable,transient_local,1') == ('reliable', 'transient_local', 1)
    assert parse_qos('best_effort') == ('best_effort', 'volatile', 10)
    for bad in ('', 'fast', 'reliable,forever', 'reliable,volatile,0', 'reliable,volatile,x'):
        with pytest.raises(ValueError, match='qos'):
            parse_qos(bad)
    specs = topic_specs(['odom', 'reference_path', '/clock', 'mine'],
                        ['', '', '', 'std_msgs/msg/Bool'], [])
    assert [s.msgtype for s in specs] == ['nav_msgs/msg/Odometry', 'nav_msgs/msg/Path',
                                          'rosgraph_msgs/msg/Clock', 'std_msgs/msg/Bool']
    assert specs[1].durability == 'transient_local' and specs[1].depth == 1
    assert specs[2].reliability == 'best_effort'
    with pytest.raises(ValueError, match="topic 'mine'"):
        topic_specs(['mine'], [], [])
    with pytest.raises(ValueError, match='types'):
        topic_specs(['odom', 'cmd_vel'], ['nav_msgs/msg/Odometry'], [])


@pytest.mark.ros
@pytest.mark.parametrize(('pub_node', 'storage', 'sig'), [
    (174, 'mcap', signal.SIGINT), (175, 'sqlite3', signal.SIGTERM)],
    indirect=['pub_node'])
def test_sent_equals_recorded(tmp_path: Path, pub_node: TestNode, storage: str,
                              sig: int) -> None:
    bag = tmp_path / f'bag_{storage}'
    domain = pub_node.ctx.get_domain_id()
    proc = start_recorder(bag, domain, f'storage:={storage}', 'flush_interval:=0.5')
    try:
        sent, _pubs = publish_set(pub_node, n_odom=400, n_state=250)
        time.sleep(1.0)  # let the last messages arrive
        rc = stop(proc, sig)
    finally:
        if proc.poll() is None:
            proc.kill()
    log = bag.with_suffix('.log').read_text()
    assert rc == 0, log
    got = read_bag(bag)
    for topic, msgs in sent.items():
        assert len(got[topic]) == len(msgs), (topic, log)
        assert decoded(topic, got[topic]) == decoded(topic, msgs), topic
    assert got['/clock'] == []  # declared, subscribed, nothing sent
    # the decoded payload is the one sent
    odom = [TYPESTORE.deserialize_cdr(b, 'nav_msgs/msg/Odometry') for b in got['/odom']]
    assert [o.header.stamp.sec for o in odom] == list(range(400))
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())
    info = meta['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == storage
    assert info['message_count'] == 400 + 250 + 1
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in info['topics_with_message_count']}
    assert counts['/odom'] == 400 and counts['/controller_state'] == 250
    assert counts['/reference_path'] == 1
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles'][0]
           for t in info['topics_with_message_count']}
    assert qos['/reference_path']['durability'] == 'transient_local'
    assert qos['/clock']['reliability'] == 'best_effort'
    custom = info['custom_data']
    assert custom['complete'] == 'true'
    assert custom['messages_received'] == custom['messages_written'] == str(651)
    assert (bag / info['relative_file_paths'][0]).exists()
    assert 'received 651, written 651' in log


@pytest.mark.ros
@pytest.mark.parametrize(('pub_node', 'storage'), [(176, 'mcap'), (177, 'sqlite3')],
                         indirect=['pub_node'])
def test_sigkill_leaves_readable_bag(tmp_path: Path, pub_node: TestNode, storage: str) -> None:
    bag = tmp_path / f'killed_{storage}'
    domain = pub_node.ctx.get_domain_id()
    proc = start_recorder(bag, domain, f'storage:={storage}', 'flush_interval:=0.2',
                          "topics:=['odom', 'controller_state', 'reference_path']")
    try:
        sent, _pubs = publish_set(pub_node, n_odom=150, n_state=100)
        time.sleep(1.0)  # > several flush intervals after the last message
        proc.kill()
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    got = read_bag(bag)
    for topic, msgs in sent.items():
        assert decoded(topic, got[topic]) == decoded(topic, msgs), topic
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())
    assert info['rosbag2_bagfile_information']['custom_data']['complete'] == 'false'


@pytest.mark.ros
def test_invalid_storage_refused(tmp_path: Path) -> None:
    bag = tmp_path / 'bad'
    with claim_domain() as domain:
        proc = start_recorder(bag, domain, 'storage:=zip')
        rc = proc.wait(30)
    log = bag.with_suffix('.log').read_text()
    assert rc == 2
    assert "parameter 'storage' = 'zip' is not valid; valid: one of mcap, sqlite3" in log
    assert not bag.exists()
