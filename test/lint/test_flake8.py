"""
ament_flake8 over the package, as ROS 2 ament_python packages carry it.

Its docstring codes (D, the flake8-docstrings plugin running pydocstyle) are
checked by ``test_pep257.py``: ament_pep257 runs pydocstyle over the same
files with every one of those codes selected (``test_pep257_selects_every_code_
flake8_docstrings_would`` there), so flake8 runs here without that plugin
(disabled as flake8 disables an off-by-default plugin): each file's
docstrings are parsed once, not twice.
"""

from pathlib import Path

from ament_flake8.main import main_with_errors
import flake8_docstrings
import pytest

pytestmark = pytest.mark.slow  # every test here takes more than a few seconds

ROOT = Path(__file__).resolve().parents[2]
PATHS = ('smc_tracker', 'test', 'bench', 'setup.py')


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(flake8_docstrings.pep257Checker, 'off_by_default', True, raising=False)
    paths = [str(ROOT / p) for p in PATHS]
    rc, errors = main_with_errors(argv=paths)
    assert rc == 0, f'Found {len(errors)} code style errors / warnings:\n' + '\n'.join(errors)
