"""docs/parameters.md documents every declared parameter (tables generated from the schema)."""

from pathlib import Path

from docgen import render
from smc_tracker.params import SCHEMAS

ROOT = Path(__file__).resolve().parents[3]
PAGE = ROOT / 'docs' / 'parameters.md'


def test_parameter_page_matches_schema():
    page = PAGE.read_text()
    assert render(page) == page, (
        'docs/parameters.md is stale: run python test/support/docgen.py '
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


def test_interfaces_lists_the_metric_keys_of_the_schema_in_force() -> None:
    from smc_tracker.core.metrics import METRIC_KEYS, SEGMENT_KEYS
    text = (ROOT / 'docs' / 'interfaces.md').read_text()
    section = text.split('## Metrics JSON keys', 1)[1].split('\n## ', 1)[0]
    lists = [part for part in section.split('`')[1::2] if ',' in part]
    listed = [k.strip() for part in lists for k in part.split(',')]
    assert [k for k in listed if k in METRIC_KEYS] == list(METRIC_KEYS)
    assert [k for k in listed if k in SEGMENT_KEYS] == list(SEGMENT_KEYS)
    for old in ('reaching_time_s', 'chattering_index'):   # schema 1
        assert old not in listed


def test_paper_page_states_where_r_of_21_crosses_one() -> None:
    """docs/paper.md section 8: R(s) < 1 for |s| < 0.551 with the section 4 gains."""
    from smc_tracker.core.controllers import _r_proposed, ControllerParams
    from smc_tracker.core.ops import SCALAR
    prm = ControllerParams(alpha=0.3, beta=0.3, gamma=0.2, p=0.3)
    assert _r_proposed(SCALAR, 0.551, prm) < 1.0 < _r_proposed(SCALAR, 0.552, prm)
    assert round(_r_proposed(SCALAR, 0.6, prm), 3) == 1.029
    text = (ROOT / 'docs' / 'paper.md').read_text()
    assert '`R(s) < 1` for `|s| < 0.551`; `R(0.6) = 1.029`' in ' '.join(text.split())


def test_design_page_states_the_boundary_layer_gain_of_the_code() -> None:
    """docs/design.md 4.3: kv + l/B with B = 4 l dt (core.rest.boundary_layers)."""
    from smc_tracker.core.controllers import ControllerParams
    from smc_tracker.core.ops import SCALAR
    from smc_tracker.core.rest import boundary_layers
    text = ' '.join((ROOT / 'docs' / 'design.md').read_text().split())
    for dt, total in ((0.001, 290), (0.01, 65)):
        prm = ControllerParams(dt=dt)
        b1, _ = boundary_layers(SCALAR, prm)
        assert round(prm.rest_kv + prm.l1 / b1) == total
        assert f'|s| <= f_m / {total}' in text
