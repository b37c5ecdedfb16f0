"""
The package's layout: the command line on top of the library, modules of one idea.

The library (every package but :mod:`smc_tracker.cli`) imports nothing of the
command line; a command imports no private name of another; no module is
over 600 lines; the installed package holds no test or docs helper.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
PACKAGE = ROOT / 'smc_tracker'
MAX_LINES = 600


def _imports(path: Path) -> list[tuple[str, list[str]]]:
    """Return (module, names) of each absolute import of ``path`` (``import m``: no names)."""
    out: list[tuple[str, list[str]]] = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.module, [a.name for a in node.names]))
    return out


def layout_faults(package: Path) -> list[str]:
    """Every breach of the module docstring's rules below ``package`` (a ``smc_tracker``)."""
    faults = []
    for path in sorted(package.rglob('*.py')):
        rel = path.relative_to(package)
        n = len(path.read_text().splitlines())
        if n > MAX_LINES:
            faults.append(f'{rel}: {n} lines')
        in_cli = rel.parts[0] == 'cli'
        for mod, names in _imports(path):
            if not in_cli and (mod == 'smc_tracker.cli' or mod.startswith('smc_tracker.cli.')):
                faults.append(f'{rel}: the library imports {mod}')
            if in_cli and mod.startswith('smc_tracker.cli.'):
                private = [x for x in names if x.startswith('_')]
                if private:
                    faults.append(f'{rel}: imports {", ".join(private)} of {mod}')
    return faults


def test_the_package_keeps_its_layout() -> None:
    assert layout_faults(PACKAGE) == []
    assert not list((PACKAGE / 'tools').rglob('*.py'))   # the commands are cli/
    for helper in ('docgen.py', 'rest_checks.py'):   # test and docs helpers: test/support
        assert not list(PACKAGE.rglob(helper)), helper
        assert (ROOT / 'test' / 'support' / helper).is_file()


def test_the_layout_check_finds_each_breach(tmp_path: Path) -> None:
    (tmp_path / 'core').mkdir()
    (tmp_path / 'cli').mkdir()
    (tmp_path / 'core' / 'a.py').write_text('from smc_tracker.cli import options\n')
    (tmp_path / 'cli' / 'b.py').write_text('from smc_tracker.cli.simulate import _txt, main\n')
    (tmp_path / 'cli' / 'c.py').write_text('x = 1\n' * (MAX_LINES + 1))
    (tmp_path / 'cli' / 'd.py').write_text('from smc_tracker.cli.simulate import main\n')
    assert layout_faults(tmp_path) == ['cli/b.py: imports _txt of smc_tracker.cli.simulate',
                                       f'cli/c.py: {MAX_LINES + 1} lines',
                                       'core/a.py: the library imports smc_tracker.cli']
