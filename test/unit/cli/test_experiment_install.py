"""
``smc-tracker experiment`` from an installed package: what it names and what it starts.

The report names the git commit only of a checkout that holds the imported
package (never of a repository the package happens to be installed inside),
and the node processes of the ``--ros`` runs (the launcher's) import the same
package without assuming a source tree.
"""

from __future__ import annotations

import os
from pathlib import Path
import site
import subprocess

import pytest
import smc_tracker
from smc_tracker.experiment import provenance
from smc_tracker.launcher import system

ROOT = Path(__file__).resolve().parents[3]


def _git(cwd: Path, *args: str) -> None:
    subprocess.run(['git', *args], cwd=cwd, check=True, capture_output=True,
                   env={**os.environ, 'GIT_AUTHOR_NAME': 't', 'GIT_AUTHOR_EMAIL': 't@t',
                        'GIT_COMMITTER_NAME': 't', 'GIT_COMMITTER_EMAIL': 't@t'})


def test_checkout_names_its_commit() -> None:
    """Imported from this repository: the report line names its HEAD."""
    assert provenance.checkout_root() == ROOT
    head = subprocess.run(['git', 'rev-parse', 'HEAD'], cwd=ROOT, capture_output=True,
                          text=True, check=True).stdout.strip()
    assert provenance.provenance_line().startswith(f'- git commit: `{head}`')


@pytest.mark.parametrize('where', ['inside', 'top_untracked', 'outside'])
def test_installed_package_names_no_foreign_commit(tmp_path: Path, where: str,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """A package inside another repository, untracked at its top, or in none: no commit."""
    repo = tmp_path / 'repo'
    repo.mkdir()
    _git(repo, 'init', '-q')
    (repo / 'README').write_text('another project\n')
    _git(repo, 'add', 'README')
    _git(repo, 'commit', '-q', '-m', 'other')
    pkg = {'inside': repo / 'lib' / 'site-packages' / 'smc_tracker',
           'top_untracked': repo / 'smc_tracker',
           'outside': tmp_path / 'venv' / 'site-packages' / 'smc_tracker'}[where]
    pkg.mkdir(parents=True)
    (pkg / '__init__.py').write_text('')
    monkeypatch.setattr(provenance, 'package_dir', lambda: pkg)
    assert provenance.checkout_root() is None
    line = provenance.provenance_line()
    assert line.startswith('- package: smc_tracker ') and 'installed' in line, line
    assert 'git commit' not in line


def test_node_env_adds_a_source_tree_only(tmp_path: Path,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """A node process: localhost, its domain; PYTHONPATH gets a source tree, not a site dir."""
    monkeypatch.setenv('PYTHONPATH', 'elsewhere')
    sp = Path(site.getsitepackages()[0])
    monkeypatch.setattr(smc_tracker, '__file__', str(sp / 'smc_tracker' / '__init__.py'))
    env = system.node_env(207)
    assert (env['ROS_DOMAIN_ID'], env['ROS_AUTOMATIC_DISCOVERY_RANGE']) == ('207', 'LOCALHOST')
    assert env['PYTHONPATH'] == 'elsewhere'
    tree = tmp_path / 'src'
    monkeypatch.setattr(smc_tracker, '__file__', str(tree / 'smc_tracker' / '__init__.py'))
    assert system.node_env(207)['PYTHONPATH'] == str(tree.resolve()) + os.pathsep + 'elsewhere'
    monkeypatch.delenv('PYTHONPATH')
    assert system.node_env(208)['PYTHONPATH'] == str(tree.resolve())
