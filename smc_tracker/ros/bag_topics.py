"""
Which topics the recorder records, with which message type and publisher QoS (no rclpy).

The ``topics``, ``types`` and ``qos`` parameters of ``bag_recorder`` become
:class:`TopicSpec` records (:func:`topic_specs`); an empty ``types`` or
``qos`` entry takes the package's own for a package topic. A QoS is
``'reliability[,durability[,depth]]'`` (:func:`parse_qos`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from smc_tracker import interface as ifc
from smc_tracker.errors import BadConfigError
from smc_tracker.params.schema import RECORDED_TOPICS

__all__ = ['DEFAULT_TOPICS', 'DURABILITIES', 'PACKAGE_TOPICS', 'RELIABILITIES', 'TopicSpec',
           'parse_qos', 'topic_specs']

# relative topic name -> (message type, publisher QoS 'reliability,durability,depth')
DEFAULT_TOPICS: dict[str, tuple[str, str]] = {
    name: (ifc.TOPIC_TYPES[name], ifc.TOPIC_QOS[name].text) for name in RECORDED_TOPICS
}
# type and QoS of every topic of the package: a `topics` entry naming one needs no `types`
PACKAGE_TOPICS: dict[str, tuple[str, str]] = {
    name: (ifc.TOPIC_TYPES[name], ifc.TOPIC_QOS[name].text) for name in ifc.TOPIC_TYPES
}
RELIABILITIES = ('reliable', 'best_effort')
DURABILITIES = ('volatile', 'transient_local')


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
        raise BadConfigError(msg)
    rel = parts[0]
    dur = parts[1] if len(parts) > 1 else 'volatile'
    if rel not in RELIABILITIES:
        msg = f'{field}: reliability must be one of {sorted(RELIABILITIES)}, got {rel!r}'
        raise BadConfigError(msg)
    if dur not in DURABILITIES:
        msg = f'{field}: durability must be one of {sorted(DURABILITIES)}, got {dur!r}'
        raise BadConfigError(msg)
    try:
        depth = int(parts[2]) if len(parts) > 2 else 10
    except ValueError:
        msg = f'{field}: depth must be an integer, got {parts[2]!r}'
        raise BadConfigError(msg) from None
    if depth < 1:
        msg = f'{field}: depth must be >= 1, got {depth}'
        raise BadConfigError(msg)
    return rel, dur, depth


def topic_specs(topics: Sequence[str], types: Sequence[str],
                qos: Sequence[str]) -> list[TopicSpec]:
    """Topic specs from the parameter lists; empty entries take the package's (PACKAGE_TOPICS)."""
    if len(types) not in (0, len(topics)):
        msg = f'types: must be empty or have one entry per topic ({len(topics)}), got {len(types)}'
        raise BadConfigError(msg)
    if len(qos) not in (0, len(topics)):
        msg = f'qos: must be empty or have one entry per topic ({len(topics)}), got {len(qos)}'
        raise BadConfigError(msg)
    specs: list[TopicSpec] = []
    seen: set[str] = set()
    for i, name in enumerate(topics):
        if not name:
            msg = f'topics[{i}]: empty topic name'
            raise BadConfigError(msg)
        if name in seen:
            msg = f'topics[{i}]: {name!r} listed twice'
            raise BadConfigError(msg)
        seen.add(name)
        default = PACKAGE_TOPICS.get(name)
        msgtype = types[i] if types and types[i] else (default[0] if default else '')
        if not msgtype:
            msg = f'types[{i}]: no message type for topic {name!r} (not a package topic)'
            raise BadConfigError(msg)
        qtext = qos[i] if qos and qos[i] else (default[1] if default else 'reliable')
        rel, dur, depth = parse_qos(qtext, f'qos[{i}]')
        specs.append(TopicSpec(name, msgtype, rel, dur, depth))
    return specs
