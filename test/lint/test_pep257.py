"""ament_pep257 over the package, as ROS 2 ament_python packages carry it."""

from pathlib import Path

from ament_pep257.main import main
import pytest

pytestmark = pytest.mark.slow  # every test here takes more than a few seconds

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    rc = main(argv=[str(ROOT / 'smc_tracker'), str(ROOT / 'test'), str(ROOT / 'bench')])
    assert rc == 0, 'Found code style errors / warnings'
