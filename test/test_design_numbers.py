"""
Every measured number of docs/design.md sections 1-2 is regenerated from the committed code.

``docs/scripts/design_numbers.py`` computes them (a few minutes); this test runs it and
checks that (a) each number it produces is written in those sections as it formats it,
and (b) every decimal number in those sections is either one of them or a set-up value
of the allowlist below (parameters, tolerances, times of the set-up), so that no
measured number can be left behind when the code changes.
"""

from __future__ import annotations

from functools import lru_cache
import importlib.util
from pathlib import Path
import re
import sys
from typing import Any

import pytest

pytestmark = pytest.mark.slow  # every test here takes more than a few seconds

ROOT = Path(__file__).resolve().parents[1]
DESIGN = ROOT / 'docs' / 'design.md'

# set-up values written in sections 1-2 (not measured): gains, tolerances, periods, poses
SETUP = {
    '0.2', '0.3', '0.1', '0.05', '0.005', '0.5', '1.5', '0.001', '0.01', '3.5', '2.5',
    '7.7', '0.6', '5.6',
    '2.1', '2.2', '2.3', '2.4',   # section numbers
}


def _module() -> Any:
    path = ROOT / 'docs' / 'scripts' / 'design_numbers.py'
    spec = importlib.util.spec_from_file_location('smc_design_numbers', path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


@lru_cache(maxsize=1)
def _numbers() -> dict[str, str]:
    return dict(_module().numbers())


def _sections() -> str:
    text = DESIGN.read_text()
    start = text.index('## 1.')
    end = text.index('## 3.')
    return text[start:end]


def _decimals(text: str) -> set[str]:
    return set(re.findall(r'(?<![\w.])\d+\.\d+(?:e-?\d+)?(?![\w.])|(?<![\w.])\d+e-\d+', text))


def test_every_generated_number_is_in_the_text() -> None:
    text = _sections()
    missing = {k: v for k, v in _numbers().items() if v not in text}
    assert not missing, f'numbers design.md sections 1-2 do not show (name: value): {missing}'


def test_every_decimal_of_the_text_is_generated_or_set_up() -> None:
    generated = set()
    for v in _numbers().values():
        generated |= _decimals(v) | {v}
    stray = sorted(_decimals(_sections()) - generated - SETUP)
    assert not stray, f'decimals in design.md sections 1-2 that no script produces: {stray}'
