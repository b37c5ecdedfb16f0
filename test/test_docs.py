"""The README documents every declared parameter (tables generated from the schema)."""

from pathlib import Path

from smc_tracker.params import SCHEMAS
from smc_tracker.tools.docgen import render

ROOT = Path(__file__).resolve().parents[1]


def test_readme_parameter_tables_match_schema():
    readme = (ROOT / 'README.md').read_text()
    assert render(readme) == readme, (
        'README parameter tables are stale: run python -m smc_tracker.tools.docgen '
        '--write README.md')


def test_every_parameter_has_a_row():
    readme = (ROOT / 'README.md').read_text()
    for node, specs in SCHEMAS.items():
        assert f'#### `{node}`' in readme
        for s in specs:
            assert f'| `{s.name}` |' in readme, (node, s.name)
