"""The recorder takes any package topic by name alone (the README's recording line)."""

from __future__ import annotations

from pathlib import Path
import re

import pytest
from smc_tracker import interface as ifc
from smc_tracker.ros.recorder_node import topic_specs

# needs the ROS 2 Python packages (rclpy, messages); no DDS traffic
pytestmark = [pytest.mark.ros, pytest.mark.load_tolerant]

ROOT = Path(__file__).resolve().parents[2]


def _readme_topics() -> list[str]:
    text = (ROOT / 'README.md').read_text()
    m = re.search(r'bag_recorder --ros-args .*-p "topics:=\[([^\]]*)\]"', text)
    assert m, 'README has no bag_recorder recording line'
    return [t.strip() for t in m.group(1).split(',')]


def test_the_readme_recording_line_resolves_every_topic() -> None:
    topics = _readme_topics()
    assert {'odom', 'controller_state', 'active_trajectory', 'trajectory'} <= set(topics)
    specs = {s.name: s for s in topic_specs(topics, [], [])}
    assert list(specs) == topics
    for name, spec in specs.items():
        assert spec.msgtype == ifc.TOPIC_TYPES[name], name
    # latched as the controller publishes it, so a late recorder still gets it
    assert specs['active_trajectory'].durability == 'transient_local'
    assert specs['trajectory'].durability == 'transient_local'
    assert specs['odom'].durability == 'volatile'


def test_a_topic_outside_the_package_still_needs_its_type() -> None:
    with pytest.raises(ValueError, match=r"types\[0\]: no message type for topic 'mine'"):
        topic_specs(['mine'], [], [])
