"""The numerical core type-checks with mypy (configuration in setup.cfg)."""

from pathlib import Path

from mypy import api

ROOT = Path(__file__).resolve().parents[1]


def test_mypy_core():
    out, err, rc = api.run(['--config-file', str(ROOT / 'setup.cfg'),
                            str(ROOT / 'smc_tracker' / 'core')])
    assert rc == 0, out + err
