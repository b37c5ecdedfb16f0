"""
The parameter schema declares each range once, and the core dataclasses agree with it.

A parameter that sets a field of a frozen core dataclass (ControllerParams,
LimitParams, RobotParams, DisturbanceParams) takes its range from
:mod:`smc_tracker.core.ranges`, which the dataclasses check against too. The
tests here probe both at and around every bound: a value the schema refuses
must be refused by the dataclass, and one it accepts must be accepted.
"""

from __future__ import annotations

from dataclasses import fields
import math
from pathlib import Path
from typing import Any, Callable

import pytest
from smc_tracker import interface as ifc
from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.limits import LimitParams
from smc_tracker.core.model import RobotParams
from smc_tracker.core.ranges import (DISTURBANCE_RANGES, in_range, LIMIT_RANGES, PARAM_RANGES,
                                     range_text, ROBOT_RANGES)
from smc_tracker.errors import BadConfigError
from smc_tracker.params import check_value, load_config, ParamSpec, SCHEMAS
from smc_tracker.params.recorder_schema import RECORDED_TOPICS, STORAGES
from smc_tracker.params.robot_schema import NODE_SEED_RANGE
from smc_tracker.params.spec import NODE_DT_RANGE

ROOT = Path(__file__).resolve().parents[3]
CONFIG = ROOT / 'config' / 'smc_tracker.yaml'


def _core(node: str, name: str) -> tuple[Callable[[Any], object], tuple[Any, ...]] | None:
    """Return the dataclass a parameter sets (a constructor of that one field) and its range."""
    head, _, tail = name.rpartition('.')
    if node == 'smc_controller' and not head and name in PARAM_RANGES:
        return (lambda v: ControllerParams(**{name: v})), PARAM_RANGES[name]
    if node == 'smc_controller' and head == 'limits':
        return (lambda v: LimitParams(**{tail: v})), LIMIT_RANGES[tail]
    if node in ('smc_controller', 'sim_robot') and head == 'robot':
        return (lambda v: RobotParams(**{tail: v})), ROBOT_RANGES[tail]
    if node == 'sim_robot' and head == 'disturbance' and tail in DISTURBANCE_RANGES:
        return (lambda v: DisturbanceParams(**{tail: v})), DISTURBANCE_RANGES[tail]
    return None


# parameters whose node range is narrower than the core field's (each one a reason)
NARROWER = {('smc_controller', 'dt'): NODE_DT_RANGE,
            ('sim_robot', 'disturbance.seed'): NODE_SEED_RANGE}
CORE_BACKED = [(node, s) for node, specs in SCHEMAS.items() for s in specs
               if _core(node, s.name) is not None]


def _probes(spec: ParamSpec) -> list[Any]:
    lo, hi = spec.lo, spec.hi
    assert lo is not None and hi is not None
    if spec.ptype == 'int':
        return [int(lo) - 1, int(lo), int(lo) + 1, int(hi) - 1, int(hi), int(hi) + 1]
    out = [lo, hi, 0.5 * (lo + hi), lo - 1.0, hi + 1.0, math.nan, math.inf, -math.inf]
    for b in (lo, hi):
        out += [math.nextafter(b, -math.inf), math.nextafter(b, math.inf)]
    return [float(v) for v in out]


def _accepts(make: Callable[[], object]) -> bool:
    try:
        make()
    except ValueError:
        return False
    return True


def test_the_core_backed_parameters_are_found() -> None:
    names = {(node, s.name) for node, s in CORE_BACKED}
    # the controller's model has every robot field; sim_robot the four of the simulated body
    # (mu and the joint friction are the controller's model only)
    assert len(names) == len(PARAM_RANGES) + len(LIMIT_RANGES) + 2 * len(ROBOT_RANGES) - 3 \
        + len(DISTURBANCE_RANGES)
    assert ('smc_controller', 'dt') in names and ('sim_robot', 'disturbance.seed') in names


@pytest.mark.parametrize('node,spec', CORE_BACKED, ids=[f'{n}:{s.name}' for n, s in CORE_BACKED])
def test_schema_range_is_the_core_range(node: str, spec: ParamSpec) -> None:
    found = _core(node, spec.name)
    assert found is not None
    make, rng = found
    if (node, spec.name) in NARROWER:
        # the node's range lies inside the core's: every value it accepts, the core does
        rng = NARROWER[node, spec.name]
        core = found[1]
        assert in_range(rng[0], core) and in_range(rng[1], core), spec.name
    assert (spec.lo, spec.hi, spec.lo_open, spec.hi_open) == rng
    assert spec.range_text() == range_text(rng)
    for v in _probes(spec):
        by_schema = _accepts(lambda v=v: check_value(spec, v))
        assert by_schema == in_range(v, rng), (spec.name, v)
        by_core = _accepts(lambda v=v: make(v))
        if (node, spec.name) in NARROWER:
            assert by_core or not by_schema, (spec.name, v)
            continue
        assert by_core == by_schema, (
            f'{node}: {spec.name} = {v!r}: the schema {"accepts" if by_schema else "refuses"} '
            f'it ({spec.range_text()}), the dataclass does not agree')


def test_only_the_period_and_the_seed_are_narrower_on_a_node() -> None:
    """The node's dt is a timer period too (>= 0.1 ms); offline runs step down to 1 us."""
    assert set(NARROWER) == {('smc_controller', 'dt'), ('sim_robot', 'disturbance.seed')}
    assert PARAM_RANGES['dt'][0] < NODE_DT_RANGE[0]
    ControllerParams(dt=5e-5)   # test_controllers halves 1e-4
    DisturbanceParams(seed=10_000 * 1_000_003)   # bench_simulate's seeds of a large batch


def test_every_numeric_field_has_one_range() -> None:
    """Each numeric dataclass field is in its range table, and each table entry is a field."""
    for cls, table in ((ControllerParams, PARAM_RANGES), (LimitParams, LIMIT_RANGES),
                       (RobotParams, ROBOT_RANGES), (DisturbanceParams, DISTURBANCE_RANGES)):
        inst = cls()
        numeric = {f.name for f in fields(cls)
                   if isinstance(getattr(inst, f.name), (int, float))
                   and not isinstance(getattr(inst, f.name), bool)}
        assert numeric == set(table), cls.__name__


def test_every_controller_field_is_a_parameter() -> None:
    """Every ControllerParams range is a smc_controller parameter (none is left unsettable)."""
    names = {s.name for s in SCHEMAS['smc_controller']}
    assert set(PARAM_RANGES) <= names
    assert {f'limits.{n}' for n in LIMIT_RANGES} <= names
    assert {f'robot.{n}' for n in ROBOT_RANGES} <= names
    assert {f'disturbance.{n}' for n in DISTURBANCE_RANGES} <= {s.name for s in
                                                                SCHEMAS['sim_robot']}


def test_each_parameter_is_declared_once() -> None:
    for node, specs in SCHEMAS.items():
        names = [s.name for s in specs]
        assert len(names) == len(set(names)), node
        for s in specs:
            assert s.description and s.description == s.description.strip(), (node, s.name)
            if s.ptype in ('double', 'int'):
                assert s.lo is not None and s.hi is not None, (node, s.name)
                assert _accepts(lambda s=s: check_value(s, s.default)), (node, s.name)


def test_the_recorder_parameters_are_in_the_schema() -> None:
    """bag_recorder declares exactly the schema's entries (it has no declaration of its own)."""
    specs = {s.name: s for s in SCHEMAS['bag_recorder']}
    assert set(specs) == {'bag_path', 'storage', 'topics', 'types', 'qos', 'flush_interval',
                          'queue_depth', 'no_publisher_warning'}
    assert all(s.read_only for s in specs.values())
    assert specs['storage'].choices == STORAGES
    assert tuple(specs['topics'].default) == RECORDED_TOPICS
    assert set(RECORDED_TOPICS) <= set(ifc.TOPIC_TYPES)
    src = (ROOT / 'smc_tracker' / 'ros' / 'recorder_node.py').read_text()
    assert 'declare_parameter(' not in src and 'ParameterDescriptor(' not in src
    assert "SCHEMAS['bag_recorder']" in src


def test_a_bad_recorder_value_is_refused_offline(tmp_path: Path) -> None:
    text = CONFIG.read_text()
    assert '/**/bag_recorder:\n  ros__parameters:\n' in text
    bad = tmp_path / 'bad.yaml'
    bad.write_text(text.replace('/**/bag_recorder:\n  ros__parameters:\n',
                                '/**/bag_recorder:\n  ros__parameters:\n    storage: zip\n'))
    line = bad.read_text().splitlines().index('    storage: zip') + 1
    with pytest.raises(BadConfigError, match=rf"bad.yaml:{line}: node 'bag_recorder': "
                                             r"parameter 'storage' = 'zip' is not valid"):
        load_config(bad)
    good = tmp_path / 'good.yaml'
    good.write_text(text.replace('/**/bag_recorder:\n  ros__parameters:\n',
                                 '/**/bag_recorder:\n  ros__parameters:\n'
                                 '    flush_interval: 0.5\n'))
    cfg = load_config(good)
    assert cfg.recorder == {'use_sim_time': False, 'flush_interval': 0.5}
    assert cfg.params['bag_recorder']['flush_interval'] == 0.5
    assert cfg.params['bag_recorder']['queue_depth'] == 1000


def test_each_default_period_and_the_default_gains_are_written_once() -> None:
    """A node's dt is NODE_DT, the offline one ControllerParams' SIM_DT; the metrics' gains its."""
    import re
    from smc_tracker.core import metrics
    from smc_tracker.core.controllers import SIM_DT
    from smc_tracker.params.spec import NODE_DT
    assert ControllerParams().dt == SIM_DT
    assert {node: {s.name: s.default for s in specs}['dt'] for node, specs in SCHEMAS.items()
            if node != 'bag_recorder'} == dict.fromkeys(
                ('reference_publisher', 'smc_controller', 'sim_robot', 'physical_robot'), NODE_DT)
    literal = re.compile(r"ParamSpec\('dt', 'double', [0-9]")
    for path in sorted((ROOT / 'smc_tracker' / 'params').glob('*.py')):
        assert not literal.search(path.read_text()), path.name
    cp = ControllerParams()
    assert metrics.DEFAULT_GAINS == (cp.k1, cp.k2, cp.l1, cp.l2)
    src = (ROOT / 'smc_tracker' / 'core' / 'metrics.py').read_text()
    assert not re.search(r'DEFAULT_GAINS = \(\s*[0-9]', src)
