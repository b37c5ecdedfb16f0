"""One error type per failure class, in one tree; the CLI turns only those into exit 2."""

from __future__ import annotations

import ast
from collections import Counter
from pathlib import Path
import re
from typing import Any, Callable

import pytest

from smc_tracker import errors
from smc_tracker.bag.read import read_run
from smc_tracker.cli import main as cli, simulate as simulate_cmd
from smc_tracker.errors import (BadBagError, BadConfigError, BadInputError, SmcTrackerError,
                                TrajectoryError)
from smc_tracker.params import inputs
from smc_tracker.params.inputs import parse_pose

ROOT = Path(__file__).resolve().parents[3]


TREE = [getattr(errors, name) for name in errors.__all__ if name != 'SmcTrackerError']


@pytest.mark.parametrize('cls', TREE, ids=[c.__name__ for c in TREE])
def test_each_error_is_a_package_error_and_a_value_error(cls: type) -> None:
    assert issubclass(cls, SmcTrackerError) and issubclass(cls, ValueError)
    args = ('why', 'k1') if cls is errors.ParameterError else ('why',)
    with pytest.raises(ValueError, match='why'):   # old `except ValueError` callers still work
        raise cls(*args)


def test_the_tree_holds_the_classes_the_package_raises() -> None:
    """The core's trajectory error and the schema's parameter error are the tree's own."""
    assert {c.__name__ for c in TREE} >= {'BadInputError', 'BadBagError', 'BadConfigError',
                                          'ParameterError', 'TrajectoryError', 'InputError',
                                          'NonFiniteError'}
    from smc_tracker.core import trajectory
    from smc_tracker.params import loader, schema
    assert trajectory.TrajectoryError is TrajectoryError
    assert schema.ParameterError is loader.ParameterError is errors.ParameterError
    assert issubclass(errors.ParameterError, BadConfigError)


def _core_cases() -> list[tuple[str, Callable[[], Any], type, str]]:
    from smc_tracker.core.controllers import ControllerParams
    from smc_tracker.core.disturbance import DisturbanceParams
    from smc_tracker.core.excite import Excite
    from smc_tracker.core.limits import LimitParams
    from smc_tracker.core.model import RobotParams
    from smc_tracker.core.path_timing import PlanLimits
    from smc_tracker.core.references import Circle, FigureEight, PiecewiseVelocity, SmoothArcs
    from smc_tracker.core.references import Waypoints
    from smc_tracker.core.simulate import RunSpec
    from smc_tracker.tuning.objective import parse_aggregate, Weights
    from smc_tracker.tuning.space import build_space, parse_range
    return [
        ('gain', lambda: ControllerParams(k1=-1.0), BadConfigError, r'k1 .*-1\.0'),
        ('law', lambda: ControllerParams(law='bogus'), BadConfigError, "law .*'bogus'"),
        ('limit', lambda: LimitParams(v_max=-1.0), BadConfigError, r'limits\.v_max .*-1\.0'),
        ('robot', lambda: RobotParams(mass=0.0), BadConfigError, r'robot\.mass .*0\.0'),
        ('disturbance', lambda: DisturbanceParams(distribution='x'), BadConfigError,
         "disturbance.distribution .*'x'"),
        ('plan', lambda: PlanLimits(v_max=0.0), BadConfigError, r'plan\.v_max .*0\.0'),
        ('delay', lambda: RunSpec(delay_steps=-1), BadConfigError, 'delay_steps .*-1'),
        ('segments', lambda: PiecewiseVelocity((0.0, 0.0, 0.0), ((-1.0, 1.0, 0.0),)),
         TrajectoryError, r'segments\[0\]\.t_end .*-1\.0'),
        ('arcs', lambda: SmoothArcs((0.0, 0.0, 0.0), ((0.0, 0.0, 1.0, 0.0),)),
         TrajectoryError, r'segments\[0\] duration .*0\.0'),
        ('circle', lambda: Circle(radius=0.0), TrajectoryError, r'radius .*0\.0'),
        ('figure8', lambda: FigureEight(period=0.0), TrajectoryError, r'period .*0\.0'),
        ('excite', lambda: Excite(duration=0.0), TrajectoryError, r'duration .*0\.0'),
        ('waypoints', lambda: Waypoints((0.0,), (0.0,), (0.0,)), TrajectoryError, '2 rows'),
        ('--range', lambda: parse_range('k1'), BadInputError, "--range .*'k1'"),
        ('--weight', lambda: Weights.parse(['bogus=1']), BadInputError, "'bogus=1'"),
        ('--aggregate', lambda: parse_aggregate('2'), BadInputError, "--aggregate .*'2'"),
        ('--tune', lambda: build_space('smc', 'proposed', ['kx']), BadInputError,
         "--tune: .*'kx'"),
    ]


CORE_CASES = _core_cases()


@pytest.mark.parametrize('make,cls,words', [c[1:] for c in CORE_CASES],
                         ids=[c[0] for c in CORE_CASES])
def test_the_core_raises_the_class_of_the_failure(make: Callable[[], Any], cls: type,
                                                  words: str) -> None:
    """A bad value gets the class of its failure, its message naming the field and the value."""
    with pytest.raises(cls, match=words):
        make()


def test_a_waypoint_file_that_cannot_be_used_is_a_trajectory_error(tmp_path: Path) -> None:
    from smc_tracker.core.references import load_waypoints_csv
    with pytest.raises(TrajectoryError, match='nofile.csv.*cannot be read'):
        load_waypoints_csv(tmp_path / 'nofile.csv')
    bad = tmp_path / 'bad.csv'
    bad.write_text('t,x,y\n0,0,0\n1,x,0\n')
    with pytest.raises(TrajectoryError, match=r"bad\.csv.* row 3 column 'x'"):
        load_waypoints_csv(bad)
    one = tmp_path / 'one.csv'
    one.write_text('t,x,y\n0,0,0\n')
    with pytest.raises(TrajectoryError, match=r'one\.csv.*2 rows'):
        load_waypoints_csv(one)


# the bare ValueErrors left in the package: each an argument the calling code got wrong (a
# shape, a backend name, a period that disagrees with the runs', a node's own constant), not
# the user's input; each raise line says so in a comment
PROGRAMMING_ERRORS = {
    ('core/metrics.py', 'reach_band'): 2,
    ('core/records.py', 'RunRecord.__post_init__'): 4,
    ('core/simulate.py', 'RunSpec.__post_init__'): 1,      # plant is not a RobotParams
    ('core/simulate.py', 'SimResult.run'): 1,
    ('core/simulate.py', 'checked_signals'): 1,
    ('core/simulate.py', 'control_period'): 3,
    ('core/simulate.py', 'simulate'): 2,
    ('ros/fastpath.py', 'ReaderCheck.__init__'): 1,
    ('ros/qos.py', 'override_name'): 1,
    ('ros/raw_take.py', 'RawTaker.__init__'): 1,
    ('ros/speed_limit.py', 'TimeWarp.set_scale'): 1,
    ('ros/tracking_feedback.py', 'Remaining.__init__'): 1,
    ('ros/twin_inputs.py', 'TwinFilter.__init__'): 1,
    ('ros/watchdog.py', '_positive'): 1,
    ('tuning/batch.py', 'BatchEvaluator.simulate'): 1,
}
SAYS_WHY = '# programming error'


def _bare_value_errors(root: Path) -> tuple[Counter[tuple[str, str]], list[str]]:
    """Every ``raise ValueError`` below ``root``: (file, scope) counts, and the uncommented."""
    found: Counter[tuple[str, str]] = Counter()
    silent: list[str] = []
    for path in sorted(root.rglob('*.py')):
        rel = str(path.relative_to(root))
        lines = path.read_text().splitlines()

        def walk(node: ast.AST, where: tuple[str, ...]) -> None:
            for child in ast.iter_child_nodes(node):
                if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                    walk(child, where + (child.name,))
                    continue
                if isinstance(child, ast.Raise) and child.exc is not None:
                    exc = child.exc.func if isinstance(child.exc, ast.Call) else child.exc
                    if isinstance(exc, ast.Name) and exc.id == 'ValueError':
                        found[(rel, '.'.join(where))] += 1
                        if SAYS_WHY not in lines[child.end_lineno - 1]:
                            silent.append(f'{rel}:{child.lineno}')
                walk(child, where)
        walk(ast.parse('\n'.join(lines)), ())
    return found, silent


def test_a_bare_value_error_is_only_a_programming_error() -> None:
    """In the whole package, ``raise ValueError`` only where the list above says why."""
    found, silent = _bare_value_errors(ROOT / 'smc_tracker')
    assert dict(found) == PROGRAMMING_ERRORS
    assert not silent, f'bare ValueErrors without "{SAYS_WHY}: why": {silent}'


def test_the_scan_finds_a_bare_value_error(tmp_path: Path) -> None:
    """A new bare raise anywhere (ros/, cli/ too) is found, and one without a reason named."""
    (tmp_path / 'core').mkdir()
    (tmp_path / 'core' / 'x.py').write_text(
        'class A:\n    def f(self):\n        raise ValueError("bad")\n'
        'def g():\n    raise BadConfigError("fine")\n')
    (tmp_path / 'cli').mkdir()
    (tmp_path / 'cli' / 'y.py').write_text(
        'def h():\n    raise ValueError("x")  # programming error: a shape\n')
    found, silent = _bare_value_errors(tmp_path)
    assert found == Counter({('core/x.py', 'A.f'): 1, ('cli/y.py', 'h'): 1})
    assert silent == ['core/x.py:3']


def _node_cases(tmp_path: Path) -> list[tuple[str, Callable[[], Any], type, str]]:
    from smc_tracker.ros.bag_sink import BagSink
    from smc_tracker.ros.fleet import namespaces_of, parse_args
    from smc_tracker.ros.goal_checker import GoalTolerances
    from smc_tracker.ros.progress_checker import ProgressChecker
    from smc_tracker.ros.reference_loop import SchedulerConfig
    from smc_tracker.wire import cdr
    (tmp_path / 'bag').mkdir()
    return [
        ('storage', lambda: BagSink(tmp_path / 'new', 'zip', [], []), 'storage',
         "storage: .*'zip'"),
        ('bag_path', lambda: BagSink(tmp_path / 'bag', 'mcap', [], []), 'bag_path',
         'bag_path: .*exists already'),
        ('goal', lambda: GoalTolerances(xy_tolerance=0.0), 'goal.xy_tolerance',
         'goal xy_tolerance .*0.0'),
        ('progress', lambda: ProgressChecker(radius=-1.0), 'progress.radius',
         r'progress radius .*-1\.0'),
        ('start_mode', lambda: SchedulerConfig(start_mode='soon'), 'start_mode',
         "start_mode .*'soon'"),
        ('--robots', lambda: namespaces_of(parse_args(['--robots', '0'])), '',
         r'--robots must be in \[1, 1000\], got 0'),
        ('stamp', lambda: cdr.odom_cdr((0.0,) * 5, -1), '', 'stamp must be >= 0 ns, got -1'),
    ]


@pytest.mark.parametrize('case', range(7))
def test_the_nodes_raise_the_class_of_the_failure(tmp_path: Path, case: int) -> None:
    """A node's bad parameter is a ParameterError naming it; a fleet option, a stamp: theirs."""
    name, make, param, words = _node_cases(tmp_path)[case]
    cls = {'--robots': BadInputError, 'stamp': errors.OutOfRangeError}.get(name,
                                                                           errors.ParameterError)
    with pytest.raises(cls, match=words) as info:
        make()
    if cls is errors.ParameterError:
        assert info.value.name == param


def test_the_tools_raise_the_class_of_the_failure(tmp_path: Path) -> None:
    with pytest.raises(BadInputError, match='--initial-pose'):
        parse_pose('1,2')
    with pytest.raises(BadBagError, match='does not exist'):
        read_run(tmp_path / 'nobag')
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'not a bag at all')
    with pytest.raises(BadBagError, match='junk.mcap'):
        read_run(junk)
    bad = tmp_path / 'bad.yaml'
    bad.write_text('smc_controller:\n  ros__parameters:\n    k1: -1.0\n')
    with pytest.raises(BadConfigError, match='k1'):
        inputs.load_config(str(bad))
    with pytest.raises(BadInputError, match='--waypoints'):
        inputs.make_trajectory('waypoints')
    from smc_tracker.params import load_config, validate_flat
    with pytest.raises(BadConfigError, match=r"bad\.yaml:3: .*'k1'"):
        load_config(bad)
    with pytest.raises(BadConfigError, match="'law'"):
        validate_flat('smc_controller', {'law': 'bogus'})


def _fail_with(monkeypatch: pytest.MonkeyPatch, exc: BaseException) -> None:
    def boom(args: object) -> int:
        raise exc
    monkeypatch.setattr(simulate_cmd, 'main', boom)


@pytest.mark.parametrize('cls', [BadInputError, BadBagError, BadConfigError, SmcTrackerError])
def test_cli_exits_2_with_the_message_for_package_errors(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], cls: type) -> None:
    _fail_with(monkeypatch, cls('the reason'))
    assert cli.main(['simulate']) == 2
    err = capsys.readouterr().err
    assert err.strip() == 'smc-tracker simulate: error: the reason'


@pytest.mark.parametrize('exc', [ValueError('operands could not be broadcast'),
                                 KeyError('x'), TypeError('bug')])
def test_cli_lets_any_other_exception_through(monkeypatch: pytest.MonkeyPatch,
                                              exc: Exception) -> None:
    """A plain ValueError (a numpy shape bug, say) is a bug: its traceback is shown."""
    _fail_with(monkeypatch, exc)
    with pytest.raises(type(exc)):
        cli.main(['simulate'])


def test_cli_bad_bag_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(['analyze', str(tmp_path / 'nobag')]) == 2
    err = capsys.readouterr().err
    assert 'nobag' in err and 'Traceback' not in err


BROAD = re.compile(r'^\s*except\s*(:|\(?\s*(Base)?Exception\b)')


def test_every_broad_except_says_why() -> None:
    """``except Exception`` / ``BaseException`` / bare ``except:`` carry a reason comment."""
    bare = []
    for path in sorted((ROOT / 'smc_tracker').rglob('*.py')):
        for lineno, line in enumerate(path.read_text().splitlines(), 1):
            if BROAD.match(line):
                comment = line.split('#', 1)[1] if '#' in line else ''
                words = re.sub(r'noqa: *[A-Z]+\d+', '', comment)
                if len(re.findall(r'[A-Za-z]{2,}', words)) < 2:
                    bare.append(f'{path.relative_to(ROOT)}:{lineno}: {line.strip()}')
    assert not bare, '\n'.join(bare)


def test_a_bag_whose_odometry_step_is_no_control_period_is_a_bad_bag() -> None:
    from smc_tracker.core.controllers import ControllerParams
    from smc_tracker.analysis.bags import with_bag_period
    assert with_bag_period(ControllerParams(), 0.02, 'b').dt == 0.02
    with pytest.raises(BadBagError, match="bag 'b'.*--dt"):
        with_bag_period(ControllerParams(), 5.0, 'b')
