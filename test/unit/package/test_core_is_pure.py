"""
Nothing in ``smc_tracker/core`` names a node, a topic, a QoS or ``use_sim_time``.

The core is the control law, the models and the offline simulation; the ROS
deployment (node names, topics, QoS, per-node parameters, the node-format
YAML) lives in :mod:`smc_tracker.params`, :mod:`smc_tracker.interface` and
:mod:`smc_tracker.ros`. The topic names come from the interface module, so a
new topic is checked too.
"""

from __future__ import annotations

from pathlib import Path
import re

import pytest
from smc_tracker import interface as ifc
from smc_tracker.params import NODE_NAMES

CORE = Path(__file__).resolve().parents[3] / 'smc_tracker' / 'core'

NODES = ('smc_controller', 'sim_robot', 'reference_publisher', 'recorder', 'physical_robot')
# topic names that are also the core's own nouns (its Reference, Trajectory and the plan
# of path_timing): a hit only where the text says it is a topic ("``trajectory`` topic")
NOUNS = ('reference', 'trajectory', 'plan')


def _patterns() -> list[tuple[str, re.Pattern[str]]]:
    out = [(n, re.compile(rf'\b{n}\b')) for n in NODES]
    out += [('use_sim_time', re.compile(r'use_sim_time')),
            ('qos', re.compile(r'qos', re.IGNORECASE))]
    for topic in ifc.TOPIC_TYPES:
        name = topic.lstrip('/')
        if name in NOUNS:
            pat = rf'\b{name}\W{{0,3}}\s+topics?\b'
        elif topic.startswith('/'):   # /clock, /diagnostics: as a name, not the word
            pat = rf'(/{name}\b|[\'"`]{name}[\'"`])'
        else:
            pat = rf'\b{re.escape(name)}\b'
        out.append((f'topic {topic}', re.compile(pat)))
    return out


PATTERNS = _patterns()


def hits(text: str) -> list[str]:
    """``'line: what'`` for every forbidden name in ``text``."""
    found = []
    for lineno, line in enumerate(text.splitlines(), 1):
        for what, pat in PATTERNS:
            if pat.search(line):
                found.append(f'{lineno}: {what}: {line.strip()}')
    return found


def test_the_lists_cover_the_package() -> None:
    """Every node of the schema and every noun exception is a real name (the lists cannot rot)."""
    assert set(NOUNS) <= set(ifc.TOPIC_TYPES)
    assert {n.replace('bag_', '') for n in NODE_NAMES} == set(NODES)
    assert len(PATTERNS) == len(NODES) + 2 + len(ifc.TOPIC_TYPES)


@pytest.mark.parametrize('line', [
    "NODE = 'smc_controller'", 'the sim_robot node', 'from reference_publisher',
    'the bag recorder', "declare('use_sim_time')", 'QoSProfile(depth=1)', 'qos_overrides.x',
    "sub('odom')", 'publishes cmd_vel', "'/clock'", 'on /diagnostics',
    'the controller_state rows', 'its ``trajectory`` topic', 'the plan topic',
    'on the reference topics',
])
def test_the_scanner_finds_each_kind(line: str) -> None:
    assert hits(f'x = 1\n{line}\n'), line


@pytest.mark.parametrize('line', [
    'a Reference at t', 'sample the trajectory', "what: str = 'trajectory'",
    'time the plan', 'odometry message', 'wall-clock time', 'the nodes do the same',
])
def test_the_core_nouns_pass(line: str) -> None:
    assert not hits(line), line


def test_core_names_no_node_topic_qos_or_sim_time() -> None:
    files = sorted(CORE.glob('*.py'))
    assert len(files) >= 8
    bad = [f'{f.name}:{h}' for f in files for h in hits(f.read_text())]
    assert not bad, 'the core names ROS deployment things:\n' + '\n'.join(bad)
