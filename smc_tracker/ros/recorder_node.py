"""
Bag recorder node ``bag_recorder``: the graph's topics to a rosbag2 bag, with ``rosbags``.

Raw subscriptions hand over the CDR bytes as they arrived; they are written
unchanged (no deserialization, no re-serialization). Storage is MCAP by
default (as Jazzy's rosbag2), sqlite3 selectable; the bag is rosbag2 format
version 9 with a ``metadata.yaml``.

Crash safety: the bag writer (``ros/bag_sink.py``) makes what it wrote durable
every ``flush_interval`` seconds, so a SIGKILL leaves a bag readable up to the
last flush.

Nothing received is dropped: every message a callback receives is written;
counts received / written (and messages the middleware reports lost) are
logged at close, per topic, and kept in the bag's ``custom_data``.

Types and QoS from the graph (``ros/topic_watch.py``): each topic is subscribed
with its configured type (``types``, else the package default) and, as soon as the graph shows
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

from datetime import datetime
from functools import partial
import os
from pathlib import Path
import sys
import time
from typing import Any, Sequence

from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from smc_tracker.errors import ParameterError
from smc_tracker.params.schema import SCHEMAS, validate_flat
from smc_tracker.ros import qos as qos_helper
from smc_tracker.ros.bag_sink import bag_qos_from_profile, BagSink, ros_distro
from smc_tracker.ros.bag_topics import DEFAULT_TOPICS, parse_qos, topic_specs, TopicSpec
from smc_tracker.ros.node_main import log_lines, run_node
from smc_tracker.ros.params import check_overrides, descriptor, StartupError
from smc_tracker.ros.topic_watch import TopicState

__all__ = ['DEFAULT_TOPICS', 'TopicSpec', 'BagSink', 'RecorderNode', 'parse_qos', 'main',
           'ros_distro', 'bag_qos_from_profile']

_RELIABILITY = {'reliable': ReliabilityPolicy.RELIABLE,
                'best_effort': ReliabilityPolicy.BEST_EFFORT}
_DURABILITY = {'volatile': DurabilityPolicy.VOLATILE,
               'transient_local': DurabilityPolicy.TRANSIENT_LOCAL}


def _default_bag_path() -> str:
    return os.path.join('bags', 'rec-' + datetime.now().strftime('%Y%m%d-%H%M%S-%f'))


_GRAPH_PERIOD = 0.25  # [s] how often the graph is read for the topics' publishers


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
        self.steady = time.monotonic   # [s]: the no-publisher warning's time
        self._t0 = self.steady()
        self.topics: dict[str, TopicState] = {}
        for spec, topic in zip(self.specs, self.resolved):
            st = TopicState(spec, topic, spec.msgtype)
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

    def _subscribe(self, st: TopicState, msgtype: str) -> None:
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
                             reliability=_RELIABILITY[spec.reliability],
                             durability=_DURABILITY[spec.durability])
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
            want = st.on_graph([i.topic_type for i in infos], self.steady() - self._t0,
                               self._no_pub_after)   # ros/topic_watch.py
            log_lines(self.get_logger(), st.log)
            if want is not None:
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
            elif infos:
                self._update_route(st, infos)

    def _update_route(self, st: TopicState, infos: Sequence[Any]) -> None:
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
        raise ParameterError(msg, 'types') from None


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
