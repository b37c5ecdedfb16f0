"""Shared check of a benchmark's JSON result (the bench smoke tests)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

__all__ = ['load_result']


def load_result(out: Path, name: str) -> dict[str, Any]:
    """Read ``out/<name>.json`` and check the fields every benchmark writes."""
    path = out / f'{name}.json'
    assert path.is_file(), f'{path} not written'
    data = json.loads(path.read_text())
    for key in ('benchmark', 'machine', 'command', 'goal', 'settings'):
        assert key in data, f'{name}.json lacks {key!r}'
    assert data['benchmark'] == name
    return data
