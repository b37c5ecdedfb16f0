"""ament_flake8 over the package, as ROS 2 ament_python packages carry it."""

from pathlib import Path

from ament_flake8.main import main_with_errors
import pytest

pytestmark = pytest.mark.slow  # every test here takes more than a few seconds

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    paths = [str(ROOT / p) for p in ('smc_tracker', 'test', 'bench', 'setup.py')]
    rc, errors = main_with_errors(argv=paths)
    assert rc == 0, f'Found {len(errors)} code style errors / warnings:\n' + '\n'.join(errors)
