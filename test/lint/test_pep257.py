"""
ament_pep257 over the package, as ROS 2 ament_python packages carry it.

The files are those ``test_flake8.py`` checks; this run checks their
docstrings for flake8 too (see there).
"""

import configparser
from pathlib import Path

from ament_flake8 import main as ament_flake8
from ament_pep257.main import _ament_ignore, main
import pydocstyle
import pytest

pytestmark = pytest.mark.slow  # every test here takes more than a few seconds

ROOT = Path(__file__).resolve().parents[2]
PATHS = ('smc_tracker', 'test', 'bench', 'setup.py')


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    rc = main(argv=[str(ROOT / p) for p in PATHS])
    assert rc == 0, 'Found code style errors / warnings'


def test_pep257_selects_every_code_flake8_docstrings_would() -> None:
    """ament_pep257's codes include flake8-docstrings' under ament_flake8's configuration."""
    import flake8_docstrings
    every = set(pydocstyle.violations.ErrorRegistry.get_error_codes())
    ament = every - set(_ament_ignore)    # the 'ament' convention main() runs
    cfg = configparser.ConfigParser()
    cfg.read(Path(ament_flake8.__file__).parent / 'configuration' / 'ament_flake8.ini')
    ignored = {c.strip() for c in cfg['flake8']['extend-ignore'].split(',')}
    # flake8-docstrings' default convention (pep257), no code selected beyond it
    assert not {'docstring-convention', 'select', 'extend-select'} & set(cfg['flake8'])
    assert not getattr(flake8_docstrings.pep257Checker, 'off_by_default', False)   # on
    flake8_codes = set(pydocstyle.conventions['pep257']) - ignored
    assert flake8_codes and flake8_codes <= ament, sorted(flake8_codes - ament)
