"""The whole package type-checks with mypy (configuration in setup.cfg)."""

import configparser
from pathlib import Path
import re

from mypy import api
import pytest

pytestmark = pytest.mark.slow  # every test here takes more than a few seconds

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'setup.cfg'


def test_mypy_config_covers_the_package():
    """``mypy`` run from the repository root (setup.cfg ``files``) checks all of smc_tracker."""
    cfg = configparser.ConfigParser()
    cfg.read(CONFIG)
    assert [f.strip() for f in cfg['mypy']['files'].split(',')] == ['smc_tracker']


def test_mypy_package():
    out, err, rc = api.run(['--config-file', str(CONFIG), str(ROOT / 'smc_tracker')])
    assert rc == 0, out + err
    checked = re.search(r'in (\d+) source files?', out)
    assert checked, out
    assert int(checked.group(1)) == len(list((ROOT / 'smc_tracker').rglob('*.py')))
