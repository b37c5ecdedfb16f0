"""
Publishing a bag's messages again, raw, with their recorded timing (rclpy).

The recorded CDR bytes are published on their topics in bag order, with
their original relative timing scaled by a rate; ``/clock`` with the
recorded bag time when asked. QoS: the recorded offered profiles when the
bag has them (transient local / best effort kept), else reliable, depth 10
(transient local for ``reference_path`` and ``reference_finished``).
"""

from __future__ import annotations

import gc
import importlib
import math
import time
from typing import Any, Sequence

from smc_tracker.bag.access import match_topic, open_reader
from smc_tracker.errors import BadBagError, BadInputError

__all__ = ['republish', 'message_class', 'TRANSIENT_TOPICS']

TRANSIENT_TOPICS = ('reference_path', 'reference_finished')
SPIN_MARGIN = 0.0005  # [s] sleep until this close to a deadline, then spin-wait


def message_class(msgtype: str) -> Any:
    """Python class of ``pkg/msg/Type`` from the installed ROS interfaces."""
    parts = msgtype.split('/')
    if len(parts) != 3:
        msg = f'message type {msgtype!r} is not of the form pkg/msg/Type'
        raise BadBagError(msg)
    try:
        return getattr(importlib.import_module(f'{parts[0]}.{parts[1]}'), parts[2])
    except (ImportError, AttributeError):
        msg = f'message type {msgtype!r} is not installed (cannot import {parts[0]}.{parts[1]})'
        raise BadBagError(msg) from None


def _qos(conn: Any) -> Any:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    profiles = list(getattr(conn.ext, 'offered_qos_profiles', []) or [])
    transient = any(getattr(p.durability, 'name', '') == 'TRANSIENT_LOCAL' for p in profiles)
    best_effort = bool(profiles) and all(
        getattr(p.reliability, 'name', '') == 'BEST_EFFORT' for p in profiles)
    name = conn.topic.rsplit('/', 1)[-1]
    if not profiles:
        transient = name in TRANSIENT_TOPICS
        best_effort = conn.topic == '/clock'
    return QoSProfile(
        depth=max(10, max((p.depth for p in profiles), default=10)),
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE)


def _sleep_until(deadline: float) -> None:
    while True:
        left = deadline - time.monotonic()
        if left <= 0.0:
            return
        if left > SPIN_MARGIN:
            time.sleep(left - SPIN_MARGIN)


def republish(bag: str, rate: float = 1.0, topics: Sequence[str] | None = None,
              loop: bool = False, clock: bool = False, wait_for_subscribers: float = 0.0,
              log: Any = print) -> dict[str, int]:
    """Publish the bag's messages with their recorded timing; returns counts per topic."""
    if not (math.isfinite(rate) and rate > 0.0):
        msg = f'--rate must be a finite number > 0, got {rate!r}'
        raise BadInputError(msg)
    if not (math.isfinite(wait_for_subscribers) and wait_for_subscribers >= 0.0):
        msg = f'--wait-for-subscribers must be >= 0 [s], got {wait_for_subscribers!r}'
        raise BadInputError(msg)
    reader = open_reader(bag)
    try:
        all_topics = [c.topic for c in reader.connections]
        if topics:
            chosen = []
            for name in topics:
                t = match_topic(name, all_topics)
                if t is None:
                    msg = (f'--topics: bag {bag!r} has no topic {name!r}; its topics: '
                           f'{", ".join(sorted(set(all_topics)))}')
                    raise BadInputError(msg)
                chosen.append(t)
        else:
            chosen = list(all_topics)
        if clock:
            chosen = [t for t in chosen if t != '/clock']
        conns = [c for c in reader.connections if c.topic in set(chosen)]
        classes = {c.msgtype: message_class(c.msgtype) for c in conns}
        return _publish_loop(reader, conns, classes, rate, loop, clock, wait_for_subscribers,
                             log)
    finally:
        reader.close()


def _publish_loop(reader: Any, conns: list[Any], classes: dict[str, Any], rate: float,
                  loop: bool, clock: bool, wait_s: float, log: Any) -> dict[str, int]:
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    counts: dict[str, int] = {}
    try:
        node = rclpy.create_node('smc_tracker_replay', context=ctx)
        pubs: dict[tuple[str, str], Any] = {}
        for c in conns:
            key = (c.topic, c.msgtype)
            if key not in pubs:
                pubs[key] = node.create_publisher(classes[c.msgtype], c.topic, _qos(c))
                counts[c.topic] = 0
        clock_pub = None
        clock_cls: Any = None
        if clock:
            clock_cls = message_class('rosgraph_msgs/msg/Clock')
            clock_pub = node.create_publisher(
                clock_cls, '/clock', QoSProfile(depth=10,
                                                reliability=ReliabilityPolicy.BEST_EFFORT))
        if wait_s > 0.0:
            end = time.monotonic() + wait_s
            while time.monotonic() < end and not all(
                    p.get_subscription_count() > 0 for p in pubs.values()):
                time.sleep(0.01)
            missing = [k[0] for k, p in pubs.items() if p.get_subscription_count() == 0]
            if missing:
                log(f'no subscriber after {wait_s:g} s on: {", ".join(missing)}')
        n_total = 0
        gc.disable()  # no collector pause between two deadlines
        while True:
            first_ns: int | None = None
            start = time.monotonic()
            for conn, ns, raw in reader.messages(connections=conns):
                if first_ns is None:
                    first_ns = ns
                _sleep_until(start + (ns - first_ns) * 1e-9 / rate)
                if clock_pub is not None:
                    from builtin_interfaces.msg import Time
                    clock_pub.publish(clock_cls(clock=Time(sec=ns // 1_000_000_000,
                                                           nanosec=ns % 1_000_000_000)))
                pubs[(conn.topic, conn.msgtype)].publish(bytes(raw))
                counts[conn.topic] += 1
                n_total += 1
            if not loop or first_ns is None:
                break
        gc.enable()
        log(f'published {n_total} messages: '
            + ', '.join(f'{t}: {n}' for t, n in sorted(counts.items())))
        time.sleep(0.2)  # let reliable writers deliver the last samples
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    return counts
