"""docs/parameters.md documents every declared parameter (tables generated from the schema)."""

from pathlib import Path

from smc_tracker.params import SCHEMAS
from smc_tracker.tools.docgen import render

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / 'docs' / 'parameters.md'


def test_parameter_page_matches_schema():
    page = PAGE.read_text()
    assert render(page) == page, (
        'docs/parameters.md is stale: run python -m smc_tracker.tools.docgen '
        '--write docs/parameters.md')


def test_every_parameter_has_a_row():
    page = PAGE.read_text()
    for node, specs in SCHEMAS.items():
        assert f'#### `{node}`' in page
        for s in specs:
            assert f'| `{s.name}` |' in page, (node, s.name)


def test_a_stale_page_is_detected():
    page = PAGE.read_text()
    stale = page.replace('| `k1` |', '| `k1_old` |', 1)
    assert stale != page
    assert render(stale) != stale
