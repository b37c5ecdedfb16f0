"""
Generate docs/parameters.md and the YAML comments from the schema.

The schema is ``SCHEMAS`` of :mod:`smc_tracker.params.schema`.
``python test/support/docgen.py`` prints the tables;
``--write docs/parameters.md`` rewrites that page: its text before the
``<!-- params:begin -->`` marker and after ``<!-- params:end -->`` stays, the
tables between are generated. ``test_docs`` checks that the page is in step
with the schema, so a parameter cannot be added without its row.

``--yaml config/smc_tracker.yaml`` rewrites the comment of every parameter
line of a parameter file as the whole description and unit of its schema
entry (values, keys and the other comment lines stay as they are); a
description too long for one line goes on on the lines below, indented as
``#   ``. Under each node's ``ros__parameters:`` line it writes the list of
that node's parameters the section does not set. ``test_cli_offline`` and
``test_config_files`` check that the shipped files are in step.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import re
import sys
import textwrap

from smc_tracker.errors import BadInputError
from smc_tracker.params import SCHEMAS

BEGIN = '<!-- params:begin -->'
END = '<!-- params:end -->'


def _fmt(val: object) -> str:
    if isinstance(val, str):
        return f'`{val!r}`' if val else "`''`"
    if isinstance(val, (list, tuple)):
        return '`[' + ', '.join(str(v) if v != '' else "''" for v in val) + ']`'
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


def render(page: str) -> str:
    """Return a page's text with its parameter block regenerated."""
    if BEGIN not in page or END not in page:
        msg = f'the page has no {BEGIN} ... {END} block'
        raise BadInputError(msg)
    head, rest = page.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f'{head}{BEGIN}\n{param_tables()}{END}{tail}'


WIDTH = 99  # the longest line the YAML comments make
_SECTION = re.compile(r'^(/\S*/)?(?P<node>[A-Za-z_]\w*):\s*$')
_PARAM = re.compile(r'^(?P<head>    (?P<name>[A-Za-z_][\w.]*): [^#]*?)(\s*#.*)?$')
_MORE = '    #   '   # a continuation line of a generated comment


def comment_of(node: str, name: str) -> str | None:
    """Return the YAML comment of a parameter (description and unit), or None if unknown."""
    spec = next((s for s in SCHEMAS.get(node, ()) if s.name == name), None)
    if spec is None:
        return None
    return spec.description + (f' [{spec.unit}]' if spec.unit else '')


_UNSET = '    # not set here (their defaults: docs/parameters.md): '
_PARAMS_LINE = re.compile(r'^  ros__parameters:\s*$')


def _set_names(lines: list[str], start: int) -> set[str]:
    """Return the parameter names a section sets, from line ``start`` to the next section."""
    names = set()
    for line in lines[start:]:
        if _SECTION.match(line):
            break
        m = _PARAM.match(line)
        if m:
            names.add(m.group('name'))
    return names


def unset_comment(node: str, names: set[str]) -> list[str]:
    """Return the comment lines naming the schema parameters of ``node`` not in ``names``."""
    unset = [s.name for s in SCHEMAS.get(node, ()) if s.name not in names]
    if not unset:
        return []
    return textwrap.wrap(', '.join(unset), WIDTH, initial_indent=_UNSET,
                         subsequent_indent=_MORE, break_long_words=False,
                         break_on_hyphens=False)


def render_yaml(text: str) -> str:
    """
    Return a parameter file with its comments generated from the schema.

    Each parameter's comment is its description and unit; under each node's
    ``ros__parameters:`` line a comment names the node's parameters the
    section does not set (they take their defaults).
    """
    out: list[str] = []
    node = ''
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        i += 1
        sec = _SECTION.match(line)
        if sec:
            node = sec.group('node')
        if node in SCHEMAS and _PARAMS_LINE.match(line):
            out.append(line)
            if i < len(lines) and lines[i].startswith(_UNSET):
                i += 1
                while i < len(lines) and lines[i].startswith(_MORE):
                    i += 1   # the old list
            out += unset_comment(node, _set_names(lines, i))
            continue
        m = _PARAM.match(line)
        comment = comment_of(node, m.group('name')) if m else None
        if m is None or comment is None:
            out.append(line)
            continue
        while i < len(lines) and lines[i].startswith(_MORE):
            i += 1   # the old continuation lines
        out += textwrap.wrap(comment, WIDTH, initial_indent=f"{m.group('head')}  # ",
                             subsequent_indent=_MORE, break_long_words=False,
                             break_on_hyphens=False)
    return '\n'.join(out) + ('\n' if text.endswith('\n') else '')


def main(argv: list[str] | None = None) -> int:
    """Print the tables, or rewrite a page's block (``--write``) or a YAML's comments."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--write', metavar='PAGE.md',
                        help='rewrite the parameter block of this page in place '
                             '(docs/parameters.md)')
    parser.add_argument('--yaml', metavar='FILE.yaml',
                        help='rewrite the parameter comments of this file in place')
    args = parser.parse_args(argv)
    if args.write:
        path = Path(args.write)
        path.write_text(render(path.read_text()))
    if args.yaml:
        path = Path(args.yaml)
        path.write_text(render_yaml(path.read_text()))
    if not (args.write or args.yaml):
        sys.stdout.write(param_tables())
    return 0


if __name__ == '__main__':
    sys.exit(main())
