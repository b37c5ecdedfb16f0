"""
Bag recorder node ``bag_recorder``: the graph's topics to a rosbag2 bag, with ``rosbags``.

Raw subscriptions hand over the CDR bytes as they arrived; they are written
unchanged (no deserialization, no re-serialization). Storage is MCAP by
default (as Jazzy's rosbag2), sqlite3 selectable; the bag is rosbag2 format
version 9 with a ``metadata.yaml``.

Crash safety: every ``flush_interval`` seconds the pending messages are made
durable and a provisional ``metadata.yaml`` describing exactly what is on disk
is written, so a SIGKILL leaves a bag readable up to the last flush.

- sqlite3: the open transaction is committed (what rosbag2 relies on too).
- MCAP: a file is only readable with its footer. rosbags writes chunks of up
  to 1 MiB in memory and the footer at close, so a killed writer would leave
  an unreadable file (rosbag2 needs ``ros2 bag reindex`` / ``mcap recover`` for
  that). At each flush this node closes the pending chunk, appends a minimal
  tail (DataEnd record + a Footer with no summary, which readers handle by
  scanning) and seeks back over it; the next chunk or the final summary
  overwrites it.

Nothing received is dropped: every message a callback receives is written;
counts received / written (and messages the middleware reports lost) are
logged at close, per topic, and kept in the bag's ``custom_data``.

Types and QoS from the graph: each topic is subscribed with its configured
type (``types``, else the package default) and, as soon as the graph shows
its publishers (checked every 0.25 s), with the type they publish if that
differs (one warning; the unused subscription is destroyed, so the graph
keeps one type per topic). A topic with no publisher after
``no_publisher_warning`` seconds gets one warning. The bag's connection for a
topic is made at its first message, with the publishers' offered QoS
profiles (all of them, deadline and lifespan included) and the type hash
(RIHS01) their type support reports on the graph; a topic that got no message
is described at close with its subscribed type. The metadata says
``ros_distro`` = ``$ROS_DISTRO`` (else ``jazzy``), MCAP channels carry
``topic_type_hash`` as rosbag2 writes it. The subscriptions' QoS can be
changed with ``qos_overrides.<topic>.subscription.<policy>`` parameters
(:mod:`smc_tracker.ros.qos`), e.g. ``best_effort`` for a sensor-data topic.

Spin: :func:`smc_tracker.ros.node_main.run_node` (rclpy's ``EventsExecutor``
in a ``spin_once`` loop; SIGINT / SIGTERM only set a flag the loop checks
between callbacks, so a message or a flush is never cut in half, and the bag
is closed after the loop).
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from functools import partial
from io import BytesIO
import os
from pathlib import Path
import struct
import sys
import time
from typing import Any, Literal, Sequence

from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys import get_typestore, Stores
from rosbags.typesys.store import Typestore
from smc_tracker import interface as ifc
from smc_tracker.params.schema import RECORDED_TOPICS, SCHEMAS, validate_flat
from smc_tracker.ros import qos as qos_helper
from smc_tracker.ros.node_main import run_node
from smc_tracker.ros.params import check_overrides, descriptor, StartupError
import yaml

__all__ = ['DEFAULT_TOPICS', 'TopicSpec', 'BagSink', 'RecorderNode', 'parse_qos', 'main',
           'ros_distro', 'bag_qos_from_profile']

BAG_VERSION: Literal[9] = 9  # rosbag2 metadata / storage format version written by Jazzy
# relative topic name -> (message type, publisher QoS 'reliability,durability,depth')
DEFAULT_TOPICS: dict[str, tuple[str, str]] = {
    name: (ifc.TOPIC_TYPES[name], ifc.TOPIC_QOS[name].text) for name in RECORDED_TOPICS
}
# type and QoS of every topic of the package: a `topics` entry naming one needs no `types`
PACKAGE_TOPICS: dict[str, tuple[str, str]] = {
    name: (ifc.TOPIC_TYPES[name], ifc.TOPIC_QOS[name].text) for name in ifc.TOPIC_TYPES
}

_RELIABILITY = {'reliable': (ReliabilityPolicy.RELIABLE, QosReliability.RELIABLE),
                'best_effort': (ReliabilityPolicy.BEST_EFFORT, QosReliability.BEST_EFFORT)}
_DURABILITY = {'volatile': (DurabilityPolicy.VOLATILE, QosDurability.VOLATILE),
               'transient_local': (DurabilityPolicy.TRANSIENT_LOCAL,
                                   QosDurability.TRANSIENT_LOCAL)}


@dataclass(frozen=True)
class TopicSpec:
    """One recorded topic: name as given, message type, offered QoS of its publisher."""

    name: str          # as given (relative names resolve in the node's namespace)
    msgtype: str       # e.g. 'nav_msgs/msg/Odometry'
    reliability: str   # 'reliable' | 'best_effort'
    durability: str    # 'volatile' | 'transient_local'
    depth: int         # publisher history depth [messages]


def parse_qos(text: str, field: str = 'qos') -> tuple[str, str, int]:
    """
    Parse ``'reliability[,durability[,depth]]'`` into its three parts.

    Defaults: durability ``volatile``, depth 10.
    """
    parts = [p.strip().lower() for p in text.split(',') if p.strip()]
    if not parts or len(parts) > 3:
        msg = f"{field}: expected 'reliability[,durability[,depth]]', got {text!r}"
        raise ValueError(msg)
    rel = parts[0]
    dur = parts[1] if len(parts) > 1 else 'volatile'
    if rel not in _RELIABILITY:
        msg = f'{field}: reliability must be one of {sorted(_RELIABILITY)}, got {rel!r}'
        raise ValueError(msg)
    if dur not in _DURABILITY:
        msg = f'{field}: durability must be one of {sorted(_DURABILITY)}, got {dur!r}'
        raise ValueError(msg)
    try:
        depth = int(parts[2]) if len(parts) > 2 else 10
    except ValueError:
        msg = f'{field}: depth must be an integer, got {parts[2]!r}'
        raise ValueError(msg) from None
    if depth < 1:
        msg = f'{field}: depth must be >= 1, got {depth}'
        raise ValueError(msg)
    return rel, dur, depth


def topic_specs(topics: Sequence[str], types: Sequence[str],
                qos: Sequence[str]) -> list[TopicSpec]:
    """Topic specs from the parameter lists; empty entries take the package's (PACKAGE_TOPICS)."""
    if len(types) not in (0, len(topics)):
        msg = f'types: must be empty or have one entry per topic ({len(topics)}), got {len(types)}'
        raise ValueError(msg)
    if len(qos) not in (0, len(topics)):
        msg = f'qos: must be empty or have one entry per topic ({len(topics)}), got {len(qos)}'
        raise ValueError(msg)
    specs: list[TopicSpec] = []
    seen: set[str] = set()
    for i, name in enumerate(topics):
        if not name:
            msg = f'topics[{i}]: empty topic name'
            raise ValueError(msg)
        if name in seen:
            msg = f'topics[{i}]: {name!r} listed twice'
            raise ValueError(msg)
        seen.add(name)
        default = PACKAGE_TOPICS.get(name)
        msgtype = types[i] if types and types[i] else (default[0] if default else '')
        if not msgtype:
            msg = f'types[{i}]: no message type for topic {name!r} (not a package topic)'
            raise ValueError(msg)
        qtext = qos[i] if qos and qos[i] else (default[1] if default else 'reliable')
        rel, dur, depth = parse_qos(qtext, f'qos[{i}]')
        specs.append(TopicSpec(name, msgtype, rel, dur, depth))
    return specs


def _bag_qos(spec: TopicSpec) -> Qos:
    """Return the configured publisher QoS in rosbags form (for a publisher never seen)."""
    zero = QosTime(0, 0)  # rmw 'unspecified' (the rclpy default) for deadline, lifespan, lease
    return Qos(QosHistory.KEEP_LAST, spec.depth, _RELIABILITY[spec.reliability][1],
               _DURABILITY[spec.durability][1], zero, zero, QosLiveliness.AUTOMATIC, zero,
               False)


def _qos_time(d: Duration) -> QosTime:
    ns = int(d.nanoseconds)
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def bag_qos_from_profile(profile: QoSProfile) -> Qos:
    """Return a publisher's offered profile (from the graph) in rosbags form, every policy."""
    return Qos(QosHistory[profile.history.name], int(profile.depth),
               QosReliability[profile.reliability.name], QosDurability[profile.durability.name],
               _qos_time(profile.deadline), _qos_time(profile.lifespan),
               QosLiveliness[profile.liveliness.name],
               _qos_time(profile.liveliness_lease_duration),
               bool(profile.avoid_ros_namespace_conventions))


def ros_distro() -> str:
    """Return the distro the bag metadata names: ``$ROS_DISTRO``, else ``jazzy``."""
    return os.environ.get('ROS_DISTRO', '').strip() or 'jazzy'


@dataclass
class _Route:
    """What the next connection of a topic is made with."""

    msgtype: str
    qos: list[Qos]
    type_hash: str   # RIHS01_<hex> from the graph, '' = computed from the typestore


class BagSink:
    """Bag writer: a rosbags :class:`Writer` with counts per topic and a crash-safe ``flush``."""

    _MCAP_TAIL = (b'\x0f' + struct.pack('<QI', 4, 0)                     # DataEnd, crc 0
                  + b'\x02' + struct.pack('<QQQI', 20, 0, 0, 0)          # Footer, no summary
                  + b'\x89MCAP0\r\n')

    def __init__(self, path: Path, storage: str, specs: Sequence[TopicSpec],
                 resolved: Sequence[str], typestore: Typestore | None = None) -> None:
        """
        Open a new bag at ``path`` (must not exist) for the topics ``resolved``.

        A topic's connection is made at its first message (:meth:`route`
        tells with which type, QoS and hash), or at close if none came.
        """
        plugins = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
        if storage not in plugins:
            msg = f'storage: must be one of {sorted(plugins)}, got {storage!r}'
            raise ValueError(msg)
        if path.exists():
            msg = f'bag_path: {str(path)!r} exists already; a bag is never overwritten'
            raise ValueError(msg)
        self.typestore = typestore or get_typestore(Stores.ROS2_JAZZY)
        for spec, topic in zip(specs, resolved):
            self.check_type(spec.msgtype, topic)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.storage = storage
        self.distro = ros_distro()
        self.writer = Writer(path, version=BAG_VERSION, storage_plugin=plugins[storage])
        self.writer.set_custom_data('recorder', 'smc_tracker bag_recorder')
        self.writer.open()
        st: Any = self.writer.storage
        self.type_hash_in_channels = storage == 'mcap' and self._patch_mcap_channels(st)
        if storage == 'sqlite3' and hasattr(st, 'conn'):
            st.conn.execute('UPDATE schema SET ros_distro = ?', (self.distro,))
        self.routes: dict[str, _Route] = {
            t: _Route(sp.msgtype, [_bag_qos(sp)], '') for sp, t in zip(specs, resolved)}
        self.connections: dict[tuple[str, str], Any] = {}
        self.received = dict.fromkeys(resolved, 0)
        self.written = dict.fromkeys(resolved, 0)
        self.lost = dict.fromkeys(resolved, 0)
        self.closed = False
        self._flushed_written: dict[str, int] = {}
        # durable flush relies on the storage writers of rosbags 0.10-0.11 (checked here)
        self.durable_flush = (hasattr(st, 'conn') if storage == 'sqlite3' else all(
            hasattr(st, a) for a in ('chunk', 'close_chunk', 'bio')))

    def check_type(self, msgtype: str, topic: str) -> None:
        """Raise ValueError if ``msgtype`` is not a type the bag can describe."""
        if msgtype not in self.typestore.fielddefs:
            msg = f'types: message type {msgtype!r} of topic {topic!r} is unknown'
            raise ValueError(msg)

    @staticmethod
    def _patch_mcap_channels(st: Any) -> bool:
        """
        Make rosbags' MCAP writer add ``topic_type_hash`` to each channel's metadata.

        rosbag2 (Jazzy) writes ``offered_qos_profiles`` and ``topic_type_hash``;
        rosbags 0.11 only the first. Relies on the storage writer's attributes
        (checked: without them the channels keep rosbags' metadata).
        """
        from rosbags.rosbag2 import storage_mcap as sm
        if not (all(hasattr(st, a) for a in ('channels', 'channel_stats', 'chunk', 'schemas'))
                and all(hasattr(sm, f) for f in ('Channel', 'write_string', 'write_channel'))):
            return False

        def add_connection(connection: Any, offered_qos_profiles: str) -> None:
            meta = BytesIO()
            for text in ('offered_qos_profiles', offered_qos_profiles,
                         'topic_type_hash', connection.digest):
                sm.write_string(meta, text)
            st.channels.append(sm.Channel(connection.id, connection.msgtype, connection.topic,
                                          connection.ext.serialization_format,
                                          meta.getvalue()))
            st.channel_stats[connection.id] = 0
            sm.write_channel(st.chunk.bio, st.channels[-1], st.schemas)

        st.add_connection = add_connection
        return True

    def route(self, topic: str, msgtype: str, qos: Sequence[Qos] = (),
              type_hash: str = '') -> None:
        """Set the type, offered QoS and type hash of ``topic``'s next connection."""
        self.check_type(msgtype, topic)
        old = self.routes[topic]
        self.routes[topic] = _Route(msgtype, list(qos) or old.qos, type_hash)

    def _connection(self, topic: str) -> Any:
        r = self.routes[topic]
        conn = self.connections.get((topic, r.msgtype))
        if conn is None:
            msgdef, _md5 = self.typestore.generate_msgdef(r.msgtype, ros_version=2)
            rihs01 = r.type_hash or self.typestore.hash_rihs01(r.msgtype)
            conn = self.writer.add_connection(topic, r.msgtype, msgdef=msgdef, rihs01=rihs01,
                                              offered_qos_profiles=r.qos)
            self.connections[(topic, r.msgtype)] = conn
        return conn

    def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        """Write one serialized message received on ``topic`` at ``stamp_ns`` [ns]."""
        self.received[topic] += 1
        self.writer.write(self._connection(topic), stamp_ns, data)
        self.written[topic] += 1

    @property
    def total_received(self) -> int:
        """Messages received on all topics."""
        return sum(self.received.values())

    @property
    def total_written(self) -> int:
        """Messages written on all topics."""
        return sum(self.written.values())

    def flush(self) -> None:
        """Make everything written so far durable and describe it in ``metadata.yaml``."""
        if self.closed or self._flushed_written == self.written:
            return
        st: Any = self.writer.storage  # rosbags' storage writer (its attributes, not API)
        if self.durable_flush and self.storage == 'sqlite3':
            st.conn.commit()
        elif self.durable_flush:
            if st.chunk.bio.tell():
                st.close_chunk()
            pos = st.bio.tell()
            st.bio.write(self._MCAP_TAIL)
            st.bio.flush()
            os.fsync(st.bio.fileno())
            st.bio.seek(pos)
        self._write_metadata()
        self._flushed_written = dict(self.written)

    def _write_metadata(self) -> None:
        """Provisional ``metadata.yaml`` (the writer's own replaces it at close)."""
        w = self.writer
        st: Any = w.storage
        count = sum(w.counts.values())
        start = w.min_timestamp if count else 0
        duration = max(0, w.max_timestamp - w.min_timestamp) if count else 0
        info = {
            'version': w.version,
            'storage_identifier': w.storage_plugin.name.lower(),
            'relative_file_paths': [st.path.name],
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': count,
            'topics_with_message_count': [
                {'topic_metadata': {'name': c.topic, 'type': c.msgtype,
                                    'serialization_format': _ext(c).serialization_format,
                                    'offered_qos_profiles': dump_qos_v9(
                                        _ext(c).offered_qos_profiles),
                                    'type_description_hash': c.digest},
                 'message_count': w.counts[c.id]}
                for c in w.connections],
            'compression_format': '',
            'compression_mode': '',
            'files': [{'path': st.path.name,
                       'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration},
                       'message_count': count}],
            'custom_data': dict(w.custom_data, complete='false'),
            'ros_distro': self.distro,
        }
        _dump_metadata(w.metapath, info)

    def close(self) -> None:
        """Close the bag: storage summary and the final, complete ``metadata.yaml``."""
        if self.closed:
            return
        self.closed = True
        for topic in self.routes:        # every topic asked for is described, even if empty
            if not any(t == topic for t, _m in self.connections):
                self._connection(topic)
        self.writer.set_custom_data('complete', 'true')
        self.writer.set_custom_data('messages_received', str(self.total_received))
        self.writer.set_custom_data('messages_written', str(self.total_written))
        self.writer.set_custom_data('messages_lost_in_middleware', str(sum(self.lost.values())))
        self.writer.close()
        # rosbags writes ros_distro 'rosbags'; rosbag2 writes the distro
        meta = self.writer.metapath
        data = yaml.safe_load(meta.read_text())
        data['rosbag2_bagfile_information']['ros_distro'] = self.distro
        _dump_metadata(meta, data['rosbag2_bagfile_information'])


def _dump_metadata(path: Path, info: dict[str, Any]) -> None:
    tmp = path.with_suffix('.yaml.tmp')
    with tmp.open('w', encoding='utf8') as f:
        yaml.safe_dump({'rosbag2_bagfile_information': info}, f, sort_keys=False,
                       default_flow_style=False)
    tmp.replace(path)


def _ext(connection: Any) -> Any:
    return connection.ext


def _default_bag_path() -> str:
    return os.path.join('bags', 'rec-' + datetime.now().strftime('%Y%m%d-%H%M%S-%f'))


_GRAPH_PERIOD = 0.25  # [s] how often the graph is read for the topics' publishers


@dataclass
class _Topic:
    """State of one recorded topic."""

    spec: TopicSpec
    name: str                 # resolved
    msgtype: str              # type of the current subscription
    sub: Any = None
    pending: str = ''         # type to subscribe with at the next graph check
    publishers_seen: bool = False
    warned_no_publisher: bool = False
    warned_types: frozenset[str] = frozenset()


class RecorderNode(Node):
    """Node ``bag_recorder``: subscribes raw to each topic and writes to a :class:`BagSink`."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare the parameters, open the bag, subscribe."""
        super().__init__('bag_recorder', **kwargs)
        specs = SCHEMAS['bag_recorder']
        names = {sp.name for sp in specs}
        flat = validate_flat('bag_recorder',
                             check_overrides(self, names.__contains__, kwargs.get('cli_args')))
        self.declare_parameters('', [(sp.name, flat[sp.name], descriptor(sp)) for sp in specs])

        gp = self.get_parameter
        topics = [t for t in gp('topics').value if t]
        types = list(gp('types').value)
        qos = list(gp('qos').value)
        types = [] if types == [''] else types
        qos = [] if qos == [''] else qos
        self.specs = topic_specs(topics, types, qos)
        self.resolved = [self.resolve_topic_name(sp.name) for sp in self.specs]
        for sp in self.specs:
            _message_class(sp.msgtype)
        bag_path = gp('bag_path').value or _default_bag_path()
        self.sink = BagSink(Path(bag_path), gp('storage').value, self.specs, self.resolved)
        self._depth = int(gp('queue_depth').value)
        self._no_pub_after = float(gp('no_publisher_warning').value)
        self._t0 = time.monotonic()
        self.topics: dict[str, _Topic] = {}
        for spec, topic in zip(self.specs, self.resolved):
            st = _Topic(spec, topic, spec.msgtype)
            self.topics[topic] = st
            self._subscribe(st, spec.msgtype)
        qos_helper.unused_overrides(self)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._flush_timer = self.create_timer(float(gp('flush_interval').value),
                                              self._flush, clock=steady)
        self._graph_timer = self.create_timer(_GRAPH_PERIOD, self.check_graph, clock=steady)
        if not self.sink.durable_flush:
            self.get_logger().warning(
                'this rosbags version: no durable flush; the bag is complete only after close')
        self.get_logger().info(
            f'recording {len(self.resolved)} topics to {self.sink.path} '
            f'({self.sink.storage}, ros_distro {self.sink.distro}): {", ".join(self.resolved)}')

    def _subscribe(self, st: _Topic, msgtype: str) -> None:
        """
        Subscribe ``st`` with ``msgtype``.

        A switch of type destroys the old subscription and makes the new one
        at the next graph check: under the EventsExecutor the DDS topic of a
        subscription destroyed in a callback lives until the callback has
        returned, and a topic of another type cannot be made beside it.
        """
        spec = st.spec
        profile = QoSProfile(history=HistoryPolicy.KEEP_LAST,
                             depth=max(self._depth, spec.depth),
                             reliability=_RELIABILITY[spec.reliability][0],
                             durability=_DURABILITY[spec.durability][0])
        events = SubscriptionEventCallbacks(message_lost=partial(self._on_lost, st.name),
                                            use_default_callbacks=False)
        st.sub = qos_helper.create_subscription(
            self, _message_class(msgtype), spec.name, partial(self._on_message, st.name),
            profile, event_callbacks=events, raw=True)
        st.msgtype = msgtype
        self.sink.route(st.name, msgtype)

    def check_graph(self) -> None:
        """Follow each topic's publishers: their type, their offered QoS, their type hash."""
        if self.sink.closed:
            return
        for st in self.topics.values():
            if st.pending:
                try:
                    self._subscribe(st, st.pending)
                    st.pending = ''
                except Exception as exc:  # noqa: BLE001 (RCLError: retried at the next check)
                    self.get_logger().debug(f'{st.name}: subscribing again later: {exc}')
                    continue
            infos = self.get_publishers_info_by_topic(st.name)
            if not infos:
                if (not st.publishers_seen and not st.warned_no_publisher
                        and self._no_pub_after > 0.0
                        and time.monotonic() - self._t0 >= self._no_pub_after):
                    st.warned_no_publisher = True
                    self.get_logger().warning(
                        f'{st.name}: no publisher after {self._no_pub_after:g} s; nothing '
                        f'is recorded on it until one appears (subscribed as {st.msgtype})')
                continue
            if st.warned_no_publisher and not st.publishers_seen:
                self.get_logger().info(f'{st.name}: a publisher appeared; recording it')
            st.publishers_seen = True
            types = [i.topic_type for i in infos]
            if st.msgtype not in types:
                want = max(set(types), key=types.count)
                if frozenset(types) != st.warned_types:
                    st.warned_types = frozenset(types)
                    self.get_logger().warning(
                        f'{st.name}: published as {", ".join(sorted(set(types)))}, not '
                        f'{st.msgtype} (configured): recording it as {want}')
                try:
                    self.sink.check_type(want, st.name)
                    _message_class(want)
                except ValueError as exc:
                    self.get_logger().error(f'{st.name}: cannot record {want}: {exc}')
                    continue
                if st.sub is not None:
                    self.destroy_subscription(st.sub)
                    st.sub = None
                st.pending = want
                continue
            elif len(set(types)) > 1 and frozenset(types) != st.warned_types:
                st.warned_types = frozenset(types)
                self.get_logger().warning(
                    f'{st.name}: published with several types ({", ".join(sorted(set(types)))})'
                    f'; recording {st.msgtype} only')
            self._update_route(st, infos)

    def _update_route(self, st: _Topic, infos: Sequence[Any]) -> None:
        """Offered QoS and type hash of the publishers of ``st``'s type, for its connection."""
        mine = [i for i in infos if i.topic_type == st.msgtype]
        if not mine:
            return
        hashes = {str(i.topic_type_hash) for i in mine} - {'INVALID'}
        self.sink.route(st.name, st.msgtype,
                        [bag_qos_from_profile(i.qos_profile) for i in mine],
                        sorted(hashes)[0] if len(hashes) == 1 else '')

    def messages_taken(self) -> int:
        """Count the messages taken so far (run_node drains the readers until it stops)."""
        return self.sink.total_received

    def has_publishers(self) -> bool:
        """Whether any recorded topic still has a matched publisher (run_node's drain)."""
        return any(st.sub is not None and st.sub.get_publisher_count() > 0
                   for st in self.topics.values())

    def _on_message(self, topic: str, data: bytes) -> None:
        st = self.topics[topic]
        if (topic, st.msgtype) not in self.sink.connections:
            # first message of this type: describe the connection by the graph as it is now
            self._update_route(st, self.get_publishers_info_by_topic(topic))
        self.sink.write(topic, self.get_clock().now().nanoseconds, data)

    def _flush(self) -> None:
        self.sink.flush()

    def _on_lost(self, topic: str, status: Any) -> None:
        self.sink.lost[topic] = int(status.total_count)
        self.get_logger().warning(
            f'{topic}: middleware reports {status.total_count} messages lost')

    def close(self) -> None:
        """Close the bag and log the counts, per topic."""
        if self.sink.closed:
            return
        self.sink.close()
        per_topic = ', '.join(
            f'{t} {self.sink.received[t]}/{self.sink.written[t]} ({self.topics[t].msgtype}'
            f'{"" if self.topics[t].publishers_seen else ", no publisher seen"})'
            for t in self.resolved)
        self.get_logger().info(
            f'closed {self.sink.path}: received {self.sink.total_received}, written '
            f'{self.sink.total_written}, lost in middleware {sum(self.sink.lost.values())} '
            f'(per topic received/written: {per_topic})')

    def destroy_node(self) -> None:
        """Close the bag, then destroy the node."""
        self.close()
        super().destroy_node()


def _message_class(msgtype: str) -> type:
    """Import the rclpy message class of ``'pkg/msg/Name'``."""
    try:
        pkg, kind, name = msgtype.split('/')
        mod = __import__(f'{pkg}.{kind}', fromlist=[name])
        return getattr(mod, name)
    except (ValueError, ImportError, AttributeError):
        msg = f'types: cannot import message type {msgtype!r}'
        raise ValueError(msg) from None


def _make_recorder() -> RecorderNode:
    """Build the node; a bad parameter is a :class:`StartupError` (exit code 2)."""
    try:
        return RecorderNode()
    except ValueError as exc:
        msg = f'node bag_recorder: {exc}'
        raise StartupError(msg) from None


def main(args: list[str] | None = None) -> int:
    """Run the recorder until Ctrl-C / SIGTERM / shutdown; the bag is always closed."""
    return run_node(_make_recorder, 'bag_recorder', args)


if __name__ == '__main__':
    sys.exit(main())
