"""The interface module is the one source of topic names, layouts, labels, status and QoS."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from smc_tracker import interface as ifc
from smc_tracker.bag import read

REPO = Path(__file__).resolve().parents[3]


def test_bag_reader_uses_the_interface_layout() -> None:
    assert read.CONTROLLER_STATE_FIELDS is ifc.CONTROLLER_STATE_FIELDS
    assert read.COMMAND_TOPICS == (ifc.WHEEL_TORQUES, ifc.CMD_VEL)
    assert ifc.CONTROLLER_STATE_LABEL.split(',') == list(ifc.CONTROLLER_STATE_FIELDS)
    assert len(set(ifc.CONTROLLER_STATE_FIELDS)) == len(ifc.CONTROLLER_STATE_FIELDS)
    assert set(ifc.STATUS_TEXT) == set(range(len(ifc.STATUS_TEXT)))
    assert set(ifc.TOPIC_QOS) <= set(ifc.TOPIC_TYPES)


def test_qos_spec_text() -> None:
    assert ifc.QOS_LATCHED.text == 'reliable,transient_local,1'
    assert ifc.QOS_CLOCK.text == 'best_effort,volatile,10'
    assert ifc.qos_stream(True).depth == 10000 and ifc.qos_stream(False).depth == 10


def _string_constants(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text())
    return [(n.lineno, n.value) for n in ast.walk(tree)
            if isinstance(n, ast.Constant) and isinstance(n.value, str)]


@pytest.mark.parametrize('module', ['wire/decode.py', 'wire/encode.py', 'wire/cdr.py',
                                    'wire/outgoing.py', 'wire/received.py',
                                    'ros/controller_node.py', 'ros/reference_node.py',
                                    'ros/robot_node.py'])
def test_nodes_do_not_write_the_layout_or_topic_names_again(module: str) -> None:
    """No second copy of the controller_state label, the stamp label or a topic name."""
    path = REPO / 'smc_tracker' / module
    forbidden = {ifc.CONTROLLER_STATE_LABEL, ifc.STAMP_LABEL,
                 ifc.CONTROLLER_STATE, ifc.WHEEL_TORQUES, ifc.REFERENCE_FINISHED,
                 ifc.ACTIVE_TRAJECTORY, ifc.DIAGNOSTICS, ifc.CLOCK}
    found = [(line, v) for line, v in _string_constants(path) if v in forbidden]
    assert not found, f'{module}: {found} (use smc_tracker.interface)'


@pytest.mark.ros
@pytest.mark.load_tolerant   # messages built in-process, no DDS
def test_messages_carry_the_interface_labels() -> None:
    from smc_tracker.ros import qos as rq
    from smc_tracker.wire import encode
    msg = encode.stop_state_msg(1.0, ifc.STATUS_ODOM_STALE)
    assert msg.layout.dim[0].label == ifc.CONTROLLER_STATE_LABEL
    assert len(msg.data) == len(ifc.CONTROLLER_STATE_FIELDS)
    tq = encode.torques_to_msg(1.0, 2.0, stamp_ns=42)
    assert tq.layout.dim[1].label == f'{ifc.STAMP_LABEL}42'
    p = rq.profile(ifc.QOS_LATCHED)
    assert (p.depth, p.reliability.name, p.durability.name) == (
        1, 'RELIABLE', 'TRANSIENT_LOCAL')
    p = rq.profile(ifc.QOS_CLOCK)
    assert (p.depth, p.reliability.name, p.durability.name) == (10, 'BEST_EFFORT', 'VOLATILE')
