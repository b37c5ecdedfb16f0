"""
Where a report's code came from: the git commit of a checkout, or the installed version.

A report names the code that produced it. Run from a git checkout of the
package (the ``smc_tracker`` imported is the one in that work tree), that is
the commit, ``git describe --dirty`` and the tracked files modified; run from
an installed package, its distribution version and location (git is not
asked: the directory it was installed into may lie in an unrelated
repository).
"""

from __future__ import annotations

from importlib import metadata
from pathlib import Path
import subprocess

import smc_tracker

__all__ = ['checkout_root', 'package_dir', 'provenance_line']


def package_dir() -> Path:
    """Return the directory of the imported ``smc_tracker`` package."""
    return Path(smc_tracker.__file__).resolve().parent


def _git(root: Path, *cmd: str) -> str:
    try:
        out = subprocess.run(['git', *cmd], cwd=root, capture_output=True, text=True,
                             timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return 'unknown'
    return out.stdout.strip() if out.returncode == 0 and out.stdout.strip() else 'unknown'


def checkout_root() -> Path | None:
    """
    Return the git work tree holding the imported package, None for an installed one.

    A work tree counts only if the package is its top-level ``smc_tracker``
    directory and git tracks the package's ``__init__.py`` there.
    """
    pkg = package_dir()
    top = _git(pkg, 'rev-parse', '--show-toplevel')
    if top == 'unknown' or Path(top).resolve() != pkg.parent:
        return None
    tracked = _git(pkg.parent, 'ls-files', '--error-unmatch', 'smc_tracker/__init__.py')
    return pkg.parent if tracked != 'unknown' else None


def _dirty(root: Path) -> str:
    """Tracked files with uncommitted changes (the run used them as they were)."""
    out = _git(root, 'status', '--porcelain', '--untracked-files=no')
    if out == 'unknown':
        return 'unknown'
    files = [ln.split(maxsplit=1)[1] for ln in out.splitlines() if len(ln.split()) > 1]
    return ', '.join(f'`{f}`' for f in files) if files else 'none'


def _version() -> str:
    try:
        return metadata.version('smc_tracker')
    except metadata.PackageNotFoundError:
        return 'unknown'


def provenance_line() -> str:
    """Return the report's '- git commit: ...' or '- package: ...' line (Markdown)."""
    root = checkout_root()
    if root is None:
        return f'- package: smc_tracker {_version()}, installed (not a git checkout)'
    return (f'- git commit: `{_git(root, "rev-parse", "HEAD")}` '
            f'(`git describe --always --dirty`: '
            f'`{_git(root, "describe", "--always", "--dirty")}`; '
            f'tracked files modified in the working tree: {_dirty(root)})')
