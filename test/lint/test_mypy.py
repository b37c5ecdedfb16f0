"""The whole package type-checks with mypy (configuration in setup.cfg)."""

import configparser
from pathlib import Path
import re

from mypy import api
import pytest

pytestmark = pytest.mark.slow  # every test here takes more than a few seconds

ROOT = Path(__file__).resolve().parents[2]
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


def test_core_is_checked_with_every_strict_flag():
    """
    The [mypy-smc_tracker.core.*] section turns on every per-module flag of ``mypy --strict``.

    ``test_mypy_package`` runs mypy with that configuration, so the core is
    checked with them in the same run as the rest of the package.
    """
    cfg = configparser.ConfigParser()
    cfg.read(CONFIG)
    core = cfg['mypy-smc_tracker.core.*']
    strict = ('disallow_untyped_defs', 'disallow_incomplete_defs', 'disallow_untyped_calls',
              'disallow_untyped_decorators', 'disallow_any_generics', 'disallow_subclassing_any',
              'check_untyped_defs', 'warn_return_any', 'no_implicit_reexport', 'strict_equality',
              'extra_checks')
    assert {k: core.get(k) for k in strict} == dict.fromkeys(strict, 'True')
