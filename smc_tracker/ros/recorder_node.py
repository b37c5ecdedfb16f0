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
logged at close and kept in the bag's ``custom_data``.

Spin: rclpy's ``EventsExecutor`` in a ``spin_once`` loop (2.5-5x the
messages per second of the SingleThreadedExecutor, ``docs/performance.md``).
SIGINT / SIGTERM only set a flag that the loop checks between callbacks, so a
message or a flush is never cut in half, and the bag is closed after the loop.
(An exception raised inside a callback the EventsExecutor runs does not leave
its spin, so a deferred ``KeyboardInterrupt`` would never end it.)
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from functools import partial
import os
from pathlib import Path
import signal
import struct
import sys
from typing import Any, Literal, Sequence

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys import get_typestore, Stores
from rosbags.typesys.store import Typestore
from ruamel.yaml import YAML

__all__ = ['DEFAULT_TOPICS', 'TopicSpec', 'BagSink', 'RecorderNode', 'parse_qos', 'main']

BAG_VERSION: Literal[9] = 9  # rosbag2 metadata / storage format version written by Jazzy

# relative topic name -> (message type, publisher QoS 'reliability,durability,depth')
DEFAULT_TOPICS: dict[str, tuple[str, str]] = {
    'reference': ('trajectory_msgs/msg/MultiDOFJointTrajectory', 'reliable,volatile,10'),
    'reference_path': ('nav_msgs/msg/Path', 'reliable,transient_local,1'),
    'reference_finished': ('std_msgs/msg/Bool', 'reliable,transient_local,1'),
    'odom': ('nav_msgs/msg/Odometry', 'reliable,volatile,10'),
    'wheel_torques': ('std_msgs/msg/Float64MultiArray', 'reliable,volatile,10'),
    'cmd_vel': ('geometry_msgs/msg/TwistStamped', 'reliable,volatile,10'),
    'controller_state': ('std_msgs/msg/Float64MultiArray', 'reliable,volatile,10'),
    '/clock': ('rosgraph_msgs/msg/Clock', 'best_effort,volatile,10'),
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
    """Topic specs from the parameter lists; empty entries take the defaults table."""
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
        default = DEFAULT_TOPICS.get(name)
        msgtype = types[i] if types and types[i] else (default[0] if default else '')
        if not msgtype:
            msg = f'types[{i}]: no message type for topic {name!r} (not a package topic)'
            raise ValueError(msg)
        qtext = qos[i] if qos and qos[i] else (default[1] if default else 'reliable')
        rel, dur, depth = parse_qos(qtext, f'qos[{i}]')
        specs.append(TopicSpec(name, msgtype, rel, dur, depth))
    return specs


def _bag_qos(spec: TopicSpec) -> Qos:
    """Convert the publisher's offered QoS to rosbags form (stored in the bag metadata)."""
    zero = QosTime(0, 0)  # rmw 'unspecified' (the rclpy default) for deadline, lifespan, lease
    return Qos(QosHistory.KEEP_LAST, spec.depth, _RELIABILITY[spec.reliability][1],
               _DURABILITY[spec.durability][1], zero, zero, QosLiveliness.AUTOMATIC, zero,
               False)


class BagSink:
    """Bag writer: a rosbags :class:`Writer` with counts per topic and a crash-safe ``flush``."""

    _MCAP_TAIL = (b'\x0f' + struct.pack('<QI', 4, 0)                     # DataEnd, crc 0
                  + b'\x02' + struct.pack('<QQQI', 20, 0, 0, 0)          # Footer, no summary
                  + b'\x89MCAP0\r\n')

    def __init__(self, path: Path, storage: str, specs: Sequence[TopicSpec],
                 resolved: Sequence[str], typestore: Typestore | None = None) -> None:
        """Open a new bag at ``path`` (must not exist) with one connection per topic."""
        plugins = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
        if storage not in plugins:
            msg = f'storage: must be one of {sorted(plugins)}, got {storage!r}'
            raise ValueError(msg)
        if path.exists():
            msg = f'bag_path: {str(path)!r} exists already; a bag is never overwritten'
            raise ValueError(msg)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.storage = storage
        self.typestore = typestore or get_typestore(Stores.ROS2_JAZZY)
        self.writer = Writer(path, version=BAG_VERSION, storage_plugin=plugins[storage])
        self.writer.set_custom_data('recorder', 'smc_tracker bag_recorder')
        self.writer.open()
        self.connections: dict[str, Any] = {}
        for spec, topic in zip(specs, resolved):
            if spec.msgtype not in self.typestore.fielddefs:
                self.writer.abort()
                msg = f'types: message type {spec.msgtype!r} of topic {topic!r} is unknown'
                raise ValueError(msg)
            self.connections[topic] = self.writer.add_connection(
                topic, spec.msgtype, typestore=self.typestore,
                offered_qos_profiles=[_bag_qos(spec)])
        self.received = dict.fromkeys(resolved, 0)
        self.written = dict.fromkeys(resolved, 0)
        self.lost = dict.fromkeys(resolved, 0)
        self.closed = False
        self._flushed_written: dict[str, int] = {}
        st: Any = self.writer.storage
        # durable flush relies on the storage writers of rosbags 0.10-0.11 (checked here)
        self.durable_flush = (hasattr(st, 'conn') if storage == 'sqlite3' else all(
            hasattr(st, a) for a in ('chunk', 'close_chunk', 'bio')))

    def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        """Write one serialized message received on ``topic`` at ``stamp_ns`` [ns]."""
        self.received[topic] += 1
        self.writer.write(self.connections[topic], stamp_ns, data)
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
            'ros_distro': 'rosbags',
        }
        yaml = YAML(typ='safe')
        yaml.default_flow_style = False
        tmp = w.metapath.with_suffix('.yaml.tmp')
        with tmp.open('w', encoding='utf8') as f:
            yaml.dump({'rosbag2_bagfile_information': info}, f)
        tmp.replace(w.metapath)

    def close(self) -> None:
        """Close the bag: storage summary and the final, complete ``metadata.yaml``."""
        if self.closed:
            return
        self.closed = True
        self.writer.set_custom_data('complete', 'true')
        self.writer.set_custom_data('messages_received', str(self.total_received))
        self.writer.set_custom_data('messages_written', str(self.total_written))
        self.writer.set_custom_data('messages_lost_in_middleware', str(sum(self.lost.values())))
        self.writer.close()


def _ext(connection: Any) -> Any:
    return connection.ext


def _default_bag_path() -> str:
    return os.path.join('bags', 'rec-' + datetime.now().strftime('%Y%m%d-%H%M%S-%f'))


class RecorderNode(Node):
    """Node ``bag_recorder``: subscribes raw to each topic and writes to a :class:`BagSink`."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare the parameters, open the bag, subscribe."""
        super().__init__('bag_recorder', **kwargs)
        s = ParameterType.PARAMETER_STRING
        sa = ParameterType.PARAMETER_STRING_ARRAY
        self.declare_parameter('bag_path', '', ParameterDescriptor(
            type=s, read_only=True,
            description="bag directory to create (must not exist); '' = bags/rec-<timestamp>"))
        self.declare_parameter('storage', 'mcap', ParameterDescriptor(
            type=s, read_only=True, description='storage plugin: mcap | sqlite3',
            additional_constraints='one of: mcap, sqlite3'))
        self.declare_parameter('topics', list(DEFAULT_TOPICS), ParameterDescriptor(
            type=sa, read_only=True,
            description='topics to record; relative names resolve in the node namespace'))
        self.declare_parameter('types', [''], ParameterDescriptor(
            type=sa, read_only=True,
            description="message type per topic (e.g. nav_msgs/msg/Odometry); [''] or '' "
                        'entries = the package default for that topic'))
        self.declare_parameter('qos', [''], ParameterDescriptor(
            type=sa, read_only=True,
            description="publisher QoS per topic, 'reliability[,durability[,depth]]' "
                        "(reliable|best_effort, volatile|transient_local); '' = default"))
        self.declare_parameter('flush_interval', 1.0, ParameterDescriptor(
            type=ParameterType.PARAMETER_DOUBLE, read_only=True,
            description='period of durable flushes [s] (a SIGKILL loses at most this much)',
            floating_point_range=[FloatingPointRange(from_value=0.05, to_value=3600.0)]))
        self.declare_parameter('queue_depth', 1000, ParameterDescriptor(
            type=ParameterType.PARAMETER_INTEGER, read_only=True,
            description='subscription history depth [messages] (large: nothing is dropped)',
            integer_range=[IntegerRange(from_value=1, to_value=1000000)]))

        gp = self.get_parameter
        topics = [t for t in gp('topics').value if t]
        types = list(gp('types').value)
        qos = list(gp('qos').value)
        types = [] if types == [''] else types
        qos = [] if qos == [''] else qos
        self.specs = topic_specs(topics, types, qos)
        self.resolved = [self.resolve_topic_name(sp.name) for sp in self.specs]
        bag_path = gp('bag_path').value or _default_bag_path()
        self.sink = BagSink(Path(bag_path), gp('storage').value, self.specs, self.resolved)
        depth = int(gp('queue_depth').value)
        self._subs = []
        for spec, topic in zip(self.specs, self.resolved):
            profile = QoSProfile(history=HistoryPolicy.KEEP_LAST,
                                 depth=max(depth, spec.depth),
                                 reliability=_RELIABILITY[spec.reliability][0],
                                 durability=_DURABILITY[spec.durability][0])
            cls = _message_class(spec.msgtype)
            events = SubscriptionEventCallbacks(message_lost=partial(self._on_lost, topic),
                                                use_default_callbacks=False)
            self._subs.append(self.create_subscription(
                cls, spec.name, partial(self._on_message, topic), profile,
                raw=True, event_callbacks=events))
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._flush_timer = self.create_timer(float(gp('flush_interval').value),
                                              self._flush, clock=steady)
        if not self.sink.durable_flush:
            self.get_logger().warning(
                'this rosbags version: no durable flush; the bag is complete only after close')
        self.get_logger().info(
            f'recording {len(self.resolved)} topics to {self.sink.path} '
            f'({self.sink.storage}): {", ".join(self.resolved)}')

    def _on_message(self, topic: str, data: bytes) -> None:
        self.sink.write(topic, self.get_clock().now().nanoseconds, data)

    def _flush(self) -> None:
        self.sink.flush()

    def _on_lost(self, topic: str, status: Any) -> None:
        self.sink.lost[topic] = int(status.total_count)
        self.get_logger().warning(
            f'{topic}: middleware reports {status.total_count} messages lost')

    def close(self) -> None:
        """Close the bag and log the counts."""
        if self.sink.closed:
            return
        self.sink.close()
        per_topic = ', '.join(f'{t} {self.sink.received[t]}/{self.sink.written[t]}'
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


class _StopRequest:
    """SIGINT / SIGTERM handler that only sets a flag (the spin loop checks it)."""

    def __init__(self) -> None:
        self.requested = False

    def __call__(self, signum: int, frame: Any) -> None:
        self.requested = True


_WAIT = 0.1  # [s] longest wait of one spin_once: the latency of a Ctrl-C


def main(args: list[str] | None = None) -> int:
    """Run the recorder until Ctrl-C / SIGTERM / shutdown; the bag is always closed."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = _StopRequest()
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    node = None
    code = 0
    try:
        node = RecorderNode()
        executor = EventsExecutor()
        executor.add_node(node)
        while not stop.requested and rclpy.ok():
            executor.spin_once(timeout_sec=_WAIT)
        executor.remove_node(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:
        print(f'bag_recorder: error: {exc}', file=sys.stderr)
        code = 2
    finally:
        # a second signal while the bag is closed must not cut the close short
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
