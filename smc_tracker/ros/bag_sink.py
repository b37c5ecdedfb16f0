"""
The recorder's bag writer: rosbags with counts per topic and a crash-safe flush (no rclpy).

:class:`BagSink` writes the serialized messages unchanged into a rosbag2
bag (format version 9, MCAP or sqlite3) and counts them per topic.

Crash safety: at each :meth:`BagSink.flush` (the recorder: every
``flush_interval`` seconds) the pending messages are made
durable and a provisional ``metadata.yaml`` describing exactly what is on disk
is written, so a SIGKILL leaves a bag readable up to the last flush.

- sqlite3: the open transaction is committed (what rosbag2 relies on too).
- MCAP: a file is only readable with its footer. rosbags writes chunks of up
  to 1 MiB in memory and the footer at close, so a killed writer would leave
  an unreadable file (rosbag2 needs ``ros2 bag reindex`` / ``mcap recover`` for
  that). At each flush the sink closes the pending chunk, appends a minimal
  tail (DataEnd record + a Footer with no summary, which readers handle by
  scanning) and seeks back over it; the next chunk or the final summary
  overwrites it.
"""

from __future__ import annotations

from dataclasses import dataclass
from io import BytesIO
import os
from pathlib import Path
import struct
from typing import Any, Literal, Sequence

from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys import get_typestore, Stores
from rosbags.typesys.store import Typestore
from smc_tracker.errors import ParameterError
from smc_tracker.ros.bag_topics import TopicSpec
import yaml

__all__ = ['BAG_VERSION', 'BagSink', 'bag_qos_from_profile', 'ros_distro']

BAG_VERSION: Literal[9] = 9  # rosbag2 metadata / storage format version written by Jazzy
_BAG_RELIABILITY = {'reliable': QosReliability.RELIABLE,
                    'best_effort': QosReliability.BEST_EFFORT}
_BAG_DURABILITY = {'volatile': QosDurability.VOLATILE,
                   'transient_local': QosDurability.TRANSIENT_LOCAL}


def _bag_qos(spec: TopicSpec) -> Qos:
    """Return the configured publisher QoS in rosbags form (for a publisher never seen)."""
    zero = QosTime(0, 0)  # rmw 'unspecified' (the rclpy default) for deadline, lifespan, lease
    return Qos(QosHistory.KEEP_LAST, spec.depth, _BAG_RELIABILITY[spec.reliability],
               _BAG_DURABILITY[spec.durability], zero, zero, QosLiveliness.AUTOMATIC, zero,
               False)


def _qos_time(d: Any) -> QosTime:
    """Return an rclpy Duration in rosbags form."""
    ns = int(d.nanoseconds)
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def bag_qos_from_profile(profile: Any) -> Qos:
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
            raise ParameterError(msg, 'storage')
        if path.exists():
            msg = f'bag_path: {str(path)!r} exists already; a bag is never overwritten'
            raise ParameterError(msg, 'bag_path')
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
        """Raise ParameterError (``types``) if ``msgtype`` is not a type the bag can describe."""
        if msgtype not in self.typestore.fielddefs:
            msg = f'types: message type {msgtype!r} of topic {topic!r} is unknown'
            raise ParameterError(msg, 'types')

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
