"""
Recorder and the graph (issue 12): types as published, offered QoS, type hashes, QoS overrides.

The recorder runs as its own process on a private domain; the publishers are
rclpy nodes of the test process on the same domain (real DDS on localhost).
"""

from __future__ import annotations

from io import BytesIO
from pathlib import Path
import subprocess
import sys
import time
from typing import Iterator

from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
import pytest
import rclpy
from rclpy.duration import Duration
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_helpers import claim_domain, REPO, ros_env, stop_node, wait_for
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores
import yaml

# needs the ROS 2 Python packages (rclpy, messages); DDS only on localhost; counts, QoS and
# log lines waited for (hang time-outs only): load-tolerant
pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]

HANG = 120.0   # [s] only a hang takes this long
# the recorders run in a namespace of their own: an endpoint of /cmd_vel or /odom that
# another user of the domain left in discovery (a killed node, for its lease time) does
# not meet them
NS = '/recorder_graph_test'
CMD, NOBODY, ODOM = f'{NS}/cmd_vel', f'{NS}/nobody', f'{NS}/odom'

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


class Peer:
    """An rclpy node in its own context on ``domain``."""

    def __init__(self, domain: int) -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.create_node('graph_test_peer', context=self.ctx)

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture
def peer() -> Iterator[tuple[int, Peer]]:
    with claim_domain() as domain:
        p = Peer(domain)
        try:
            yield domain, p
        finally:
            p.close()


def start_recorder(bag: Path, domain: int, *params: str, env: dict[str, str] | None = None
                   ) -> subprocess.Popen:
    cmd = [sys.executable, '-m', 'smc_tracker.ros.recorder_node', '--ros-args',
           '--log-level', f'{NS[1:]}.bag_recorder:=debug', '-r', f'__ns:={NS}',
           '-p', f'bag_path:={bag}']
    for p in params:
        cmd += ['-p', p]
    out = open(bag.with_suffix('.log'), 'w')  # noqa: SIM115 (closed by the child's exit)
    return subprocess.Popen(cmd, env=env or ros_env(domain), stdout=out,
                            stderr=subprocess.STDOUT, cwd=str(REPO))


def _stop(proc: subprocess.Popen) -> int:
    try:
        return stop_node(proc, timeout=15.0)
    finally:
        if proc.poll() is None:
            proc.kill()


def _channel_metadata(mcap: Path) -> dict[str, dict[str, str]]:
    """Topic -> channel metadata map of an MCAP file (its Channel records, opcode 0x04)."""
    data = mcap.read_bytes()
    out: dict[str, dict[str, str]] = {}
    pos = 8
    while pos + 9 <= len(data):
        op = data[pos]
        length = int.from_bytes(data[pos + 1:pos + 9], 'little')
        body = data[pos + 9:pos + 9 + length]
        pos += 9 + length
        if op == 0x06:   # chunk: its records are in the (uncompressed) records field
            bio = BytesIO(body)
            bio.seek(8 + 8 + 8 + 4)
            clen = int.from_bytes(bio.read(4), 'little')
            bio.read(clen)
            rlen = int.from_bytes(bio.read(8), 'little')
            out.update(_channel_metadata_records(bio.read(rlen)))
        elif op == 0x04:
            out.update(_channel_metadata_records(data[pos - 9 - length:pos]))
    return out


def _channel_metadata_records(buf: bytes) -> dict[str, dict[str, str]]:
    out: dict[str, dict[str, str]] = {}
    pos = 0
    while pos + 9 <= len(buf):
        op = buf[pos]
        length = int.from_bytes(buf[pos + 1:pos + 9], 'little')
        body = buf[pos + 9:pos + 9 + length]
        pos += 9 + length
        if op != 0x04:
            continue
        b = BytesIO(body)
        b.read(4)

        def string() -> str:
            n = int.from_bytes(b.read(4), 'little')
            return b.read(n).decode()
        topic = string()
        string()
        end = int.from_bytes(b.read(4), 'little') + b.tell()
        meta: dict[str, str] = {}
        while b.tell() < end:
            k = string()
            meta[k] = string()
        out[topic] = meta
    return out


@pytest.mark.ros
def test_unstamped_cmd_vel_recorded_as_twist(tmp_path: Path, peer: tuple[int, Peer]) -> None:
    """Default recorder config (TwistStamped for cmd_vel), a Twist publisher: every message."""
    domain, p = peer
    bag = tmp_path / 'bag'
    env = ros_env(domain)
    env.pop('ROS_DISTRO', None)
    # lifespan: long enough that no sample expires while a loaded recorder lags
    qos = QoSProfile(depth=10, deadline=Duration(seconds=2), lifespan=Duration(seconds=600))
    pub = p.node.create_publisher(Twist, CMD, qos)
    proc = start_recorder(bag, domain, "topics:=['cmd_vel','nobody']",
                          "types:=['','std_msgs/msg/Bool']", 'no_publisher_warning:=1.0',
                          # a reader deep enough for the whole run: a message acknowledged
                          # is not overwritten before a loaded recorder takes it
                          f'qos_overrides.{CMD}.subscription.depth:=1000', env=env)
    log_file = bag.with_suffix('.log')
    try:
        # the recorder's Twist subscription (not a TwistStamped one) matched the publisher
        assert wait_for(lambda: pub.get_subscription_count() > 0, HANG), log_file.read_text()
        graph_types = dict(p.node.get_topic_names_and_types())
        assert wait_for(lambda: dict(p.node.get_topic_names_and_types()).get(CMD)
                        == ['geometry_msgs/msg/Twist'], HANG), graph_types
        n = 300
        for i in range(n):
            m = Twist()
            m.linear.x = 0.01 * i
            m.angular.z = -float(i)
            pub.publish(m)
            # the writer keeps 10: each batch of 10 acknowledged before the next (none
            # overwritten unread)
            if i % 10 == 9:
                assert pub.wait_for_all_acked(Duration(seconds=HANG)), i
        # the no-publisher warning (after 1 s of the recorder's wall clock)
        assert wait_for(lambda: f'{NOBODY}: no publisher after' in log_file.read_text(), HANG), \
            log_file.read_text()
        rc = _stop(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    log = bag.with_suffix('.log').read_text()
    assert rc == 0, log
    with Reader(bag) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert sorted(conns) == [CMD, NOBODY], conns
        assert conns[CMD].msgtype == 'geometry_msgs/msg/Twist'
        msgs = [TYPESTORE.deserialize_cdr(d, c.msgtype) for c, _t, d in reader.messages()
                if c.topic == CMD]
        assert reader.ros_distro == 'jazzy'
    assert len(msgs) == n, log
    assert [m.angular.z for m in msgs] == [-float(i) for i in range(n)]
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['ros_distro'] == 'jazzy'
    tm = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert tm[CMD]['message_count'] == n
    meta = tm[CMD]['topic_metadata']
    # the hash the publisher's type support reports on the graph, and rosbags' own
    graph_info = p.node.get_publishers_info_by_topic(CMD)[0]
    graph_hash = str(graph_info.topic_type_hash)
    assert graph_hash.startswith('RIHS01_')
    assert meta['type_description_hash'] == graph_hash
    assert graph_hash == TYPESTORE.hash_rihs01('geometry_msgs/msg/Twist')
    offered = meta['offered_qos_profiles']
    assert len(offered) == 1, offered
    assert offered[0]['deadline'] == {'sec': 2, 'nsec': 0}, offered
    assert offered[0]['lifespan'] == {'sec': 600, 'nsec': 0}, offered
    assert offered[0]['reliability'] == 'reliable', offered
    # as the graph (DDS discovery) reports it: depth and history are not discovered
    from rosbags.rosbag2.metadata import dump_qos_v9
    from smc_tracker.ros.recorder_node import bag_qos_from_profile
    assert offered == dump_qos_v9([bag_qos_from_profile(graph_info.qos_profile)])
    channels = _channel_metadata(next(bag.glob('*.mcap')))
    assert channels[CMD]['topic_type_hash'] == graph_hash, channels
    assert 'offered_qos_profiles' in channels[CMD]
    # warnings and the per-topic counts at exit
    assert log.count(f'{CMD}: published as geometry_msgs/msg/Twist') == 1, log
    assert log.count(f'{NOBODY}: no publisher after 1 s') == 1, log
    assert f'{CMD} {n}/{n} (geometry_msgs/msg/Twist)' in log, log
    assert f'{NOBODY} 0/0 (std_msgs/msg/Bool, no publisher seen)' in log, log


@pytest.mark.ros
def test_best_effort_odom_needs_the_override(tmp_path: Path, peer: tuple[int, Peer]) -> None:
    """A best-effort odometry publisher: recorded with the QoS override, refused without it."""
    domain, p = peer
    be = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    pub = p.node.create_publisher(Odometry, ODOM, be)
    plain = start_recorder(tmp_path / 'plain', domain, "topics:=['odom']")
    over = start_recorder(tmp_path / 'over', domain, "topics:=['odom']",
                          f'qos_overrides.{ODOM}.subscription.reliability:=best_effort')
    try:
        # the override's reader matched; the plain one refused the writer (its log says so)
        assert wait_for(lambda: pub.get_subscription_count() > 0, HANG)
        assert wait_for(lambda: 'incompatible QoS' in (tmp_path / 'plain.log').read_text(),
                        HANG), (tmp_path / 'plain.log').read_text()
        assert pub.get_subscription_count() == 1
        n = 200
        for i in range(n):
            m = Odometry()
            m.header.stamp.sec = i
            pub.publish(m)
            time.sleep(0.005)
        rcs = [_stop(plain), _stop(over)]
    finally:
        for proc in (plain, over):
            if proc.poll() is None:
                proc.kill()
    logs = {k: (tmp_path / f'{k}.log').read_text() for k in ('plain', 'over')}
    assert rcs == [0, 0], logs

    def recorded(name: str) -> list[int]:
        with Reader(tmp_path / name) as r:
            return [TYPESTORE.deserialize_cdr(d, c.msgtype).header.stamp.sec
                    for c, _t, d in r.messages() if c.topic == ODOM]
    got = recorded('over')
    # best effort may lose some under load (how many is not the test's): those recorded are
    # messages sent, in the order sent
    print(f'best effort odometry: sent {n}, recorded with the override {len(got)}')
    assert got and got == sorted(set(got)) and set(got) <= set(range(n)), logs['over']
    assert recorded('plain') == []
    assert f'qos_overrides.{ODOM}.subscription.reliability' in logs['plain'], logs['plain']
    assert 'incompatible QoS' in logs['plain'], logs['plain']
    assert 'incompatible QoS' not in logs['over'], logs['over']
    assert 'match no endpoint' not in logs['over'], logs['over']


def test_bag_qos_and_distro(monkeypatch: pytest.MonkeyPatch) -> None:
    """Pure helpers: every offered policy survives; the distro comes from ROS_DISTRO."""
    from smc_tracker.ros.recorder_node import bag_qos_from_profile, ros_distro
    q = bag_qos_from_profile(QoSProfile(depth=7, deadline=Duration(seconds=1, nanoseconds=5),
                                        reliability=ReliabilityPolicy.BEST_EFFORT))
    assert q.depth == 7 and q.reliability.name == 'BEST_EFFORT'
    assert (q.deadline.sec, q.deadline.nsec) == (1, 5)
    monkeypatch.setenv('ROS_DISTRO', 'rolling')
    assert ros_distro() == 'rolling'
    monkeypatch.delenv('ROS_DISTRO')
    assert ros_distro() == 'jazzy'
