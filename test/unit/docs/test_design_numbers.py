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

# every test here takes more than a few seconds; both read the one computation of
# _numbers() (about 36 s of CPU): one xdist group keeps them in one worker (--dist
# loadgroup), where the cache serves the second
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group('design_numbers')]

ROOT = Path(__file__).resolve().parents[3]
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


# Three runs are chaotic (a diverging or far-wandering run, a minimum over its last
# 50 ms): their numbers change with the CPU (same code and numpy; numpy picks its SIMD
# kernels by the CPU's features). The text gives the value of each
# machine seen; the test holds this machine's value to the verdict it supports.
CPU_SENSITIVE = {
    # name: (value on the AVX-512 Intel Xeon of docs/performance.md, on an AVX2 AMD EPYC)
    'floor_0_floor-off': ('converges (settles 6.91 s)', 'converges (settles 6.9 s)'),
    'floor_1_floor-off': ('finite, does not converge (331 m off)',
                          'finite, does not converge (295 m off)'),
    'old_det_min': ('9.4e-5', '0.0019'),
}
DET_MIN = 0.05   # section 2.3's floor: "far below" it is below a tenth of it


def _agrees(name: str, value: str) -> str | None:
    """Return why this machine's ``value`` of a CPU-sensitive number contradicts the text."""
    if name == 'old_det_min':
        return None if float(value) < DET_MIN / 10 else f'{value} is not far below {DET_MIN}'
    verdict = value.split(' (')[0]
    if verdict != CPU_SENSITIVE[name][0].split(' (')[0]:
        return f'{value!r}: another verdict than the text {CPU_SENSITIVE[name][0]!r}'
    num = float(re.findall(r'[\d.]+', value.split(' (')[1])[0])
    if verdict == 'converges':   # the settling time within 0.1 s of the text's
        ok = abs(num - 6.91) <= 0.1
    else:                        # far from the reference: more than 100 m off
        ok = num > 100.0
    return None if ok else f'{value!r} does not support the text {CPU_SENSITIVE[name]}'


def test_every_generated_number_is_in_the_text() -> None:
    text = _sections()
    nums = _numbers()
    missing = {k: v for k, v in nums.items() if k not in CPU_SENSITIVE and v not in text}
    assert not missing, f'numbers design.md sections 1-2 do not show (name: value): {missing}'
    for name, values in CPU_SENSITIVE.items():
        for v in values:
            assert v in text, f'{name}: the text does not give the value {v!r}'
        why = _agrees(name, nums[name])
        assert why is None, f'{name}: {why}'


def test_every_decimal_of_the_text_is_generated_or_set_up() -> None:
    generated = set()
    for v in list(_numbers().values()) + [v for vs in CPU_SENSITIVE.values() for v in vs]:
        generated |= _decimals(v) | {v}
    stray = sorted(_decimals(_sections()) - generated - SETUP)
    assert not stray, f'decimals in design.md sections 1-2 that no script produces: {stray}'
