"""
Generate the README's parameter tables from the schema in ``core/config.py``.

``python -m smc_tracker.tools.docgen`` prints them; ``--write README.md``
replaces the block between the ``<!-- params:begin -->`` and
``<!-- params:end -->`` markers. ``test_docs`` checks that the README is in
step with the schema, so a parameter cannot be added without its row.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

from smc_tracker.core.config import SCHEMAS

BEGIN = '<!-- params:begin -->'
END = '<!-- params:end -->'


def _fmt(val: object) -> str:
    if isinstance(val, str):
        return f'`{val!r}`' if val else "`''`"
    if isinstance(val, (list, tuple)):
        return '`[' + ', '.join(str(v) for v in val) + ']`'
    return f'`{val}`'


def param_tables() -> str:
    """Return the markdown tables of every node's parameters."""
    out = []
    for node, specs in SCHEMAS.items():
        out.append(f'#### `{node}`\n')
        out.append('| name | type | default | range | unit | description |')
        out.append('|---|---|---|---|---|---|')
        for s in specs:
            ro = ' (read-only)' if s.read_only else ''
            desc = s.description.replace('|', '\\|')
            rng = s.range_text().replace('|', '\\|')
            out.append(f'| `{s.name}` | {s.ptype} | {_fmt(s.default)} | {rng} | {s.unit} '
                       f'| {desc}{ro} |')
        out.append('')
    return '\n'.join(out)


def render(readme: str) -> str:
    """Return ``readme`` with its parameter block regenerated."""
    if BEGIN not in readme or END not in readme:
        msg = f'README has no {BEGIN} ... {END} block'
        raise ValueError(msg)
    head, rest = readme.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f'{head}{BEGIN}\n{param_tables()}{END}{tail}'


def main(argv: list[str] | None = None) -> int:
    """Print the tables, or rewrite the README block with ``--write``."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--write', metavar='README', help='rewrite this file in place')
    args = parser.parse_args(argv)
    if args.write:
        path = Path(args.write)
        path.write_text(render(path.read_text()))
    else:
        sys.stdout.write(param_tables())
    return 0


if __name__ == '__main__':
    sys.exit(main())
