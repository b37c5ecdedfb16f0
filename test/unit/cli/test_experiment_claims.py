"""The verdict rules of the experiment's claims table, and a report whose verdicts match it."""

from __future__ import annotations

import math
from pathlib import Path
import re

import pytest

from smc_tracker.cli.main import main
from smc_tracker.core.limits import LimitParams
from smc_tracker.core.references import condition2
from smc_tracker.experiment import measure as ex, offline

pytestmark = pytest.mark.slow  # every test here takes more than a few seconds


def _st(mean: float, sd: float, lo: float, hi: float, n: int = 10) -> ex.Stat:
    return ex.Stat(mean, sd, lo, hi, n, n)


def test_time_verdict_uses_the_range_not_a_percentage() -> None:
    assert ex._time_verdict(1.0, _st(0.95, 0.05, 0.9, 1.02), 'x').startswith('consistent')
    # 1.4 s is within 50 % of 1.0 s, and still differs: the paper's value is outside the range
    v = ex._time_verdict(1.0, _st(1.4, 0.01, 1.38, 1.42), 'x')
    assert v.startswith('differs') and 'later' in v
    assert 'earlier' in ex._time_verdict(6.8, _st(3.1, 0.01, 3.09, 3.11), 'x')
    assert 'never' in ex._time_verdict(1.0, None, 'the surface')


def test_comparison_needs_twice_the_standard_error() -> None:
    # difference 0.1, standard error sqrt(2) * 0.1 / sqrt(10) = 0.045 -> 0.1 > 0.089: larger
    assert ex._larger(_st(1.1, 0.1, 1, 1.2), _st(1.0, 0.1, 0.9, 1.1)) == 'larger'
    # the same difference with sd 0.2: SE 0.089, 2 SE = 0.179 > 0.1: indistinguishable
    assert ex._larger(_st(1.1, 0.2, 1, 1.2), _st(1.0, 0.2, 0.9, 1.1)) == 'indistinguishable'
    assert ex._larger(_st(1.0, 0.01, 1, 1), _st(2.0, 0.01, 2, 2)) == 'smaller'
    assert ex._larger(None, _st(1.0, 0.0, 1, 1)) == 'not measurable'


def test_position_bound_of_condition2_under_v_max() -> None:
    """|p_r(t) - p(0)| - v_max t at t = 3 s: reference at (5, 3) + 15 (cos, sin)(pi/4)."""
    x, y = 5.0 + 15.0 * math.cos(math.pi / 4), 3.0 + 15.0 * math.sin(math.pi / 4)
    want = math.hypot(x, y) - 6.0 * 3.0   # the gap shrinks at most at 6 - 4.85 m/s: min at 3 s
    got = ex.position_bound(condition2(), LimitParams().v_max, 3.0)
    assert got == pytest.approx(want, abs=1e-9)
    assert ex.position_bound(condition2(), 100.0, 3.0) == 0.0


def _claims_rows(text: str) -> list[str]:
    part = text.split("## The paper's claims", 1)[1].split('\n## ', 1)[0]
    return [ln for ln in part.splitlines() if re.match(r'\| \d \|', ln)]


def test_report_verdicts_agree_with_their_numbers(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / 'exp'
    # the verdicts come from the runs' numbers alone: the figures (two thirds of the CPU
    # of this run) are left out; test_cli_offline.py checks that the command draws them
    monkeypatch.setattr(offline, 'offline_figures', lambda _out, _results: [])
    # a short run at 5 ms: the rule that a verdict follows from its numbers holds at any size
    assert main(['experiment', '--out', str(out), '--seeds', '2', '--dt', '0.005',
                 '--test-duration', '4.0']) == 0
    text = (out / 'experiment.md').read_text()
    rows = _claims_rows(text)
    assert len(rows) == 5
    assert 'agrees (within' not in text and '50 %' not in text
    n_checked = 0
    for row in rows:
        verdicts = re.split(r'(?<!\\)\| ', row)[-1].replace('\\|', '|')
        for m in re.finditer(r"consistent: the paper's ([0-9.]+) s lies in our range over the "
                             r'seeds \(([0-9.e-]+)–([0-9.e-]+) s\)', verdicts):
            x, lo, hi = (float(g) for g in m.groups())
            assert lo <= x <= hi, m.group(0)
            n_checked += 1
        for m in re.finditer(r'differs: ours is (earlier|later) \(([0-9.e-]+) s, range '
                             r'([0-9.e-]+)–([0-9.e-]+) s, against ([0-9.]+) s\)', verdicts):
            side, _mean, lo, hi, x = m.groups()
            assert (float(hi) < float(x)) if side == 'earlier' else (float(lo) > float(x))
            n_checked += 1
        for m in re.finditer(r'earliest posture convergence after the first entry is '
                             r'([0-9.e-]+) s', verdicts):
            assert float(m.group(1)) > 1.0
            n_checked += 1
    assert n_checked >= 5
