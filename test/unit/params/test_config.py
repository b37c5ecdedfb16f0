"""The parameter schema and load_config (no rclpy)."""

from __future__ import annotations

from dataclasses import fields
import math
from pathlib import Path

import pytest
from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.limits import LimitParams
from smc_tracker.core.model import RobotParams
from smc_tracker.core.references import Waypoints
from smc_tracker.params import defaults, load_config, SCHEMAS, validate_flat

REPO = Path(__file__).resolve().parents[3]
CONFIG = REPO / 'config' / 'smc_tracker.yaml'


def _with(tmp_path: Path, node: str, line: str) -> Path:
    """Write the shipped YAML with ``line`` replacing its key's line in ``node``'s block."""
    lines = CONFIG.read_text().splitlines()
    start = lines.index(f'/**/{node}:') + 2
    key = line.split(':')[0]
    for i in range(start, len(lines)):
        if not lines[i].startswith('    '):
            lines.insert(start, f'    {line}')
            break
        if lines[i].startswith(f'    {key}:'):
            lines[i] = f'    {line}'
            break
    else:   # the last block
        lines.append(f'    {line}')
    out = tmp_path / 'c.yaml'
    out.write_text('\n'.join(lines) + '\n')
    return out


def test_shipped_yaml_gives_the_core_defaults() -> None:
    cfg = load_config(CONFIG)
    # but for limits.tau_max: the motors of physical_robot (docs/design.md sections 5.1, 6.4)
    motors = defaults('physical_robot')['physical.tau_max']
    assert motors == 1.3 < LimitParams().tau_max
    assert cfg.controller == ControllerParams(dt=0.01, limits=LimitParams(tau_max=motors))
    assert cfg.robot == RobotParams() and cfg.disturbance == DisturbanceParams()
    assert cfg.trajectory_name == 'condition2' and cfg.duration == 17.0 and cfg.dt == 0.01
    assert cfg.initial_pose == (0.0, 0.0, 0.0) and cfg.trajectory.sample(0.0).theta == math.pi / 4
    assert cfg.output_mode == 'torque' and not cfg.lockstep


def test_yaml_lists_every_schema_parameter() -> None:
    cfg = load_config(CONFIG)
    for node, specs in SCHEMAS.items():
        assert set(cfg.params[node]) == {s.name for s in specs}
        for s in specs:
            numeric = s.ptype in ('double', 'int')
            assert s.full_description() and (not numeric or s.lo is not None)


def test_defaults_come_from_the_dataclasses() -> None:
    d = defaults('smc_controller')
    cp = ControllerParams()
    for f in fields(ControllerParams):
        if f.name not in ('limits', 'robot', 'dt'):
            assert d[f.name] == getattr(cp, f.name)
    assert d['limits.tau_max'] == LimitParams().tau_max
    assert defaults('sim_robot')['disturbance.variance'] == DisturbanceParams().variance


INVALID = [
    ('smc_controller', 'p: 1.0', "'p'"),
    ('smc_controller', 'p: 0.0', "'p'"),
    ('smc_controller', 'k1: -1.0', "'k1'"),
    ('smc_controller', 'k2: 0.0', "'k2'"),
    ('smc_controller', 'k1: 5', "'k1'"),              # an integer for a double
    ('smc_controller', 'law: bogus', "'law'"),
    ('smc_controller', 'controller: pid', "'controller'"),
    ('smc_controller', 'lookahead_filter: 0.0', "'lookahead_filter'"),
    ('smc_controller', 'limits.v_max: -1.0', "'limits.v_max'"),
    ('smc_controller', 'dt: 0.0', "'dt'"),
    ('smc_controller', 'output_mode: wheels', "'output_mode'"),
    ('smc_controller', "joint_order: ['left', 'left']", "'joint_order'"),
    ('smc_controller', 'k1: .nan', "'k1'"),
    ('smc_controller', 'gain_typo: 1.0', "'gain_typo'"),
    ('sim_robot', 'robot.mass: 0.0', "'robot.mass'"),
    ('sim_robot', 'disturbance.variance: -0.5', "'disturbance.variance'"),
    ('sim_robot', 'disturbance.period: 0.0', "'disturbance.period'"),
    ('sim_robot', 'disturbance.seed: -1', "'disturbance.seed'"),
    ('sim_robot', 'disturbance.seed: 1.5', "'disturbance.seed'"),
    ('sim_robot', 'input_mode: force', "'input_mode'"),
    ('sim_robot', 'publish_clock: 1', "'publish_clock'"),
    ('reference_publisher', 'trajectory: spiral', "'trajectory'"),
    ('reference_publisher', 'circle.radius: 0.0', "'circle.radius'"),
    ('reference_publisher', 'start_mode: later', "'start_mode'"),
    # a value naming another parameter given earlier in the block: the line is still this one
    ('smc_controller', "output_mode: 'k1'", "'output_mode'"),
    ('sim_robot', 'frame_id: 5.0', "'frame_id'"),
    ('bag_recorder', "storage: 'queue_depth'", "'storage'"),
    ('bag_recorder', 'flush_interval: 0.0', "'flush_interval'"),
]


@pytest.mark.parametrize('node, line, name', INVALID)
def test_invalid_values_are_refused_with_their_name(tmp_path: Path, node: str, line: str,
                                                    name: str) -> None:
    path = _with(tmp_path, node, line)
    with pytest.raises(ValueError) as info:
        load_config(path)
    text = str(info.value)
    assert name in text and str(path) in text and node in text
    # the message points at the offending line (3rd line of the node's block)
    lineno = path.read_text().splitlines().index(f'    {line}') + 1
    assert f'{path}:{lineno}:' in text


def test_range_is_named_in_the_message() -> None:
    with pytest.raises(ValueError, match=r"'p' = 1\.0 is out of range; valid: \(0\.0, 1\.0\)"):
        validate_flat('smc_controller', {'p': 1.0})
    with pytest.raises(ValueError, match=r'one of sign, power, proposed'):
        validate_flat('smc_controller', {'law': 'bogus'})


@pytest.mark.parametrize('text, line', [
    ('smc_controller:\n  ros__parameters:\n    k1: [1.0\n', 4),
    ('smc_controller:\n  ros__parameters:\n    k1: 1.0\n   k2: 2.0\n', 4),
    ('smc_controller:\n\tros__parameters: {}\n', 2),
])
def test_malformed_yaml_names_file_and_line(tmp_path: Path, text: str, line: int) -> None:
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ValueError, match='malformed YAML') as info:
        load_config(path)
    assert f'{path}:{line}:' in str(info.value)


def test_duplicate_key_is_refused(tmp_path: Path) -> None:
    p = tmp_path / 'd.yaml'
    p.write_text('smc_controller:\n  ros__parameters:\n    k1: 1.0\n    k1: 2.0\n')
    with pytest.raises(ValueError, match=r"d\.yaml:4: duplicate key 'k1'"):
        load_config(p)


def test_unknown_node_and_missing_block_are_refused(tmp_path: Path) -> None:
    p = tmp_path / 'a.yaml'
    p.write_text('smc_controler:\n  ros__parameters: {}\n')
    with pytest.raises(ValueError, match=r"a\.yaml:1: unknown node 'smc_controler'"):
        load_config(p)
    p.write_text('smc_controller:\n  k1: 1.0\n')
    with pytest.raises(ValueError, match='ros__parameters'):
        load_config(p)


def test_nested_groups_equal_dotted_names(tmp_path: Path) -> None:
    p = tmp_path / 'n.yaml'
    p.write_text('smc_controller:\n  ros__parameters:\n    limits:\n      v_max: 2.5\n'
                 '    law: sign\n')
    cfg = load_config(p)
    assert cfg.controller.limits.v_max == 2.5 and cfg.controller.law == 'sign'


def test_waypoint_csv_is_relative_to_the_yaml_folder(tmp_path: Path) -> None:
    sub = tmp_path / 'cfg'
    sub.mkdir()
    (sub / 'wp.csv').write_text('t,x,y\n0,0,0\n1,1,0\n2,2,1\n')
    p = sub / 'w.yaml'
    p.write_text('reference_publisher:\n  ros__parameters:\n    trajectory: waypoints\n'
                 '    waypoints.file: wp.csv\n')
    cfg = load_config(p)
    assert isinstance(cfg.trajectory, Waypoints) and cfg.duration == 2.0
    assert cfg.trajectory.sample(1.0).x == pytest.approx(1.0)
    (sub / 'wp.csv').unlink()
    with pytest.raises(ValueError, match='wp.csv'):
        load_config(p)


def test_lockstep_needs_all_three_nodes_and_one_period(tmp_path: Path) -> None:
    p = tmp_path / 'l.yaml'
    p.write_text('sim_robot:\n  ros__parameters:\n    lockstep: true\n')
    with pytest.raises(ValueError, match='lockstep'):
        load_config(p)
    p.write_text(''.join(f'{n}:\n  ros__parameters:\n    lockstep: true\n'
                         for n in ('sim_robot', 'smc_controller', 'reference_publisher'))
                 + 'smc_controller2: {}\n')
    with pytest.raises(ValueError, match='unknown node'):
        load_config(p)
    p.write_text(''.join(f'{n}:\n  ros__parameters:\n    lockstep: true\n    dt: {dt}\n'
                         for n, dt in (('sim_robot', 0.01), ('smc_controller', 0.02),
                                       ('reference_publisher', 0.01))))
    with pytest.raises(ValueError, match='one period'):
        load_config(p)
    p.write_text(''.join(f'{n}:\n  ros__parameters:\n    lockstep: true\n'
                         for n in ('sim_robot', 'smc_controller', 'reference_publisher')))
    assert load_config(p).lockstep
