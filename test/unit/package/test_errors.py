"""One error type per failure class; the CLI turns only those into exit 2 (issue 10)."""

from __future__ import annotations

from pathlib import Path
import re

import pytest

from smc_tracker.bag.read import read_run
from smc_tracker.errors import BadBagError, BadConfigError, BadInputError, SmcTrackerError
from smc_tracker.tools import cli, simulate_cmd
from smc_tracker.tools.options import parse_pose

ROOT = Path(__file__).resolve().parents[3]


@pytest.mark.parametrize('cls', [BadInputError, BadBagError, BadConfigError])
def test_each_error_is_a_package_error_and_a_value_error(cls: type) -> None:
    assert issubclass(cls, SmcTrackerError) and issubclass(cls, ValueError)
    with pytest.raises(ValueError, match='why'):   # old `except ValueError` callers still work
        raise cls('why')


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
        simulate_cmd._load_config(str(bad))
    with pytest.raises(BadInputError, match='--waypoints'):
        simulate_cmd.make_trajectory('waypoints')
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
