"""
The repository's text speaks of the package alone, and the files it cites exist.

Scanned: every tracked text file of the README, CHANGELOG, docs, the package,
bench, config and .ci (``git ls-files``; a tree without git is walked). It
fails on

- process narrative: a date or a clock time, a machine path (``/tmp/``,
  ``/home/``, ``/root/``, the build machine's work tree), an issue number,
  a "stop N", "session", "engineer", "CI run", "before this change", a
  commit hash (7 to 40 hex digits, letters and digits both);
- in the README, CHANGELOG and docs: a cited file (``docs/...``,
  ``test/test_x.py``, ``test_x.py::test_name``, ``bench/results/x.json``,
  ``smc_tracker/...``, ``core/x.py``, a relative markdown link) that does
  not exist, or a cited test function that its file does not define.

The last tests plant an issue number, a temporary-directory path and a
missing file in a copy of the docs and check that the scan reports each.
"""

from __future__ import annotations

from pathlib import Path
import re
import shutil
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[3]
SCANNED = ('README.md', 'CHANGELOG.md', 'docs', 'smc_tracker', 'bench', 'config', '.ci',
           'setup.py', 'setup.cfg', 'package.xml')
TEXT_SUFFIXES = {'.md', '.py', '.json', '.yaml', '.yml', '.txt', '.csv', '.cfg', '.xml', ''}
PROSE = ('README.md', 'CHANGELOG.md', 'docs')   # where cited files are checked

_MONTH = r'(?:Jan|Feb|Mar|Apr|May|Jun|Jul|Aug|Sep|Oct|Nov|Dec)[a-z]*\.?'
_WORK = '/wor' + 'k/'   # spelled apart, so that this file does not match itself
NARRATIVE = re.compile('|'.join([
    r'\b20[0-9]{2}-[01][0-9]-[0-3][0-9]',                 # 2026-12-21
    rf'\b[0-3]?[0-9] {_MONTH} 20[0-9]{{2}}\b',             # 15 Dec 2026
    rf'\b{_MONTH} [0-3]?[0-9],? 20[0-9]{{2}}\b',           # Dec 15, 2026
    r'\b[0-2][0-9]:[0-5][0-9](:[0-5][0-9])? ?UTC\b',       # 12:30 UTC
    r'\b[0-2][0-9]:[0-5][0-9](:[0-5][0-9])?Z\b',           # 12:30Z
    r'"(?:utc|timestamp\w*|date)"\s*:',                     # a results file's clock
    r'/tmp/', r'/home/', r'/root/', re.escape(_WORK),      # machine paths
    r'\bissues? #?[0-9]+', r'#[0-9]+\b(?=\s*\))',          # issue 12, (#12)
    r'\bstop [0-9]+\b', r'\bsessions?\b', r'\bengineers?\b', r'\bhelper-[0-9]',
    r'\bCI runs?\b', r'\bbefore this change\b', r'\bprevious version of this\b',
]), re.IGNORECASE)
# a commit hash: 7 to 40 hex digits standing alone, with letters and digits both
HASH = re.compile(r'(?<![\w.\-])[0-9a-f]{7,40}(?![\w\-])')
# words of the POSIX process API that are no narrative
ALLOWED = re.compile(r'start_new_session|os\.setsid|getsid|setsid|new session', re.IGNORECASE)

# a cited repository file: rooted at a top folder, or a module path under smc_tracker/
_PATH = r'[\w.\-]+(?:/[\w.\-]+)*\.(?:py|md|json|yaml|csv|png|txt)'
CITED = re.compile(rf'(?<![\w./\-])((?:docs|test|bench|config|smc_tracker|\.ci)/{_PATH}'
                   rf'|(?:core|ros|tools|params|tuning)/{_PATH}'
                   rf'|test_\w+\.py)(?:::(\w+))?')
LINK = re.compile(r'\]\(([^)#\s]+)(?:#[^)]*)?\)')


def tracked_files(root: Path) -> list[Path]:
    """Return the scanned text files under ``root``: git's list, else a walk of the tree."""
    try:
        out = subprocess.run(['git', 'ls-files', '--', *SCANNED], cwd=root, check=True,
                             capture_output=True, text=True, timeout=60).stdout
        names = [root / n for n in out.splitlines()]
    except (OSError, subprocess.SubprocessError):
        names = []
    if not names:
        for top in SCANNED:
            p = root / top
            names += [p] if p.is_file() else [f for f in p.rglob('*') if f.is_file()]
    return sorted(p for p in names if p.suffix in TEXT_SUFFIXES and p.is_file())


def _narrative(line: str) -> list[re.Match[str]]:
    hashes = [m for m in HASH.finditer(line)
              if re.search('[a-f]', m.group(0)) and re.search('[0-9]', m.group(0))]
    return list(NARRATIVE.finditer(line)) + hashes


def narrative_hits(root: Path, files: list[Path] | None = None) -> list[str]:
    """Return ``file:line: text`` for every line of process narrative (in ``files``)."""
    hits = []
    for path in tracked_files(root) if files is None else files:
        if path.resolve() == Path(__file__).resolve():
            continue
        for n, line in enumerate(path.read_text(errors='replace').splitlines(), 1):
            for m in _narrative(line):
                if not ALLOWED.search(line[max(0, m.start() - 12):m.end() + 12]):
                    hits.append(f'{path.relative_to(root)}:{n}: {m.group(0)!r} in '
                                f'{line.strip()[:120]}')
    return hits


def _resolve(root: Path, doc: Path, cited: str) -> Path | None:
    """Return where a cited file is, or None when it is nowhere it could be meant."""
    candidates = [root / cited, doc.parent / cited, root / 'smc_tracker' / cited]
    if re.fullmatch(r'test_\w+\.py', cited):
        candidates.extend(sorted((root / 'test').rglob(cited)))
    return next((c for c in candidates if c.exists()), None)


def missing_references(root: Path) -> list[str]:
    """Return ``file:line: cited`` for every cited file or test that does not exist."""
    missing = []
    for path in tracked_files(root):
        rel = path.relative_to(root)
        if path.suffix != '.md' or not str(rel).startswith(PROSE):
            continue
        for n, line in enumerate(path.read_text().splitlines(), 1):
            for m in CITED.finditer(line):
                found = _resolve(root, path, m.group(1))
                if found is None:
                    missing.append(f'{rel}:{n}: {m.group(0)}')
                elif m.group(2) and not re.search(rf'^\s*(async )?def {m.group(2)}\b',
                                                  found.read_text(), re.MULTILINE):
                    missing.append(f'{rel}:{n}: {m.group(0)} (no such test)')
            for m in LINK.finditer(line):
                target = m.group(1)
                if '://' in target or target.startswith('mailto:'):
                    continue
                if not (path.parent / target).exists():
                    missing.append(f'{rel}:{n}: link {target}')
    return missing


def test_no_process_narrative_in_the_repository() -> None:
    hits = narrative_hits(ROOT)
    assert not hits, f'{len(hits)} lines of process narrative:\n' + '\n'.join(hits[:40])


def test_every_cited_file_and_test_exists() -> None:
    missing = missing_references(ROOT)
    assert not missing, f'{len(missing)} cited files or tests missing:\n' + '\n'.join(missing)


def _copy_docs(tmp_path: Path) -> Path:
    root = tmp_path / 'repo'
    shutil.copytree(ROOT / 'docs', root / 'docs')
    shutil.copy(ROOT / 'README.md', root / 'README.md')
    for name in ('test', 'bench', 'config', 'smc_tracker'):
        shutil.copytree(ROOT / name, root / name,
                        ignore=shutil.ignore_patterns('__pycache__', '*.png'))
    return root


def test_planted_narrative_is_detected(tmp_path: Path) -> None:
    root = _copy_docs(tmp_path)
    doc = root / 'docs' / 'faults.md'
    assert doc in tracked_files(root)   # the walk of a tree without git finds the docs
    assert narrative_hits(root, [doc]) == []
    doc.write_text(doc.read_text() + '\nThis was fixed in issue 12.\n'
                   'The bag is in /tmp/run3/bag.\n')
    hits = narrative_hits(root, [doc])
    assert len(hits) == 2, hits
    assert "'issue 12'" in hits[0] and "'/tmp/'" in hits[1]
    assert all(h.startswith('docs/faults.md:') for h in hits)


def test_planted_missing_file_and_test_are_detected(tmp_path: Path) -> None:
    root = _copy_docs(tmp_path)
    before = missing_references(root)
    doc = root / 'docs' / 'faults.md'
    doc.write_text(doc.read_text() + '\nSee `test/test_no_such_file.py`, '
                   '`test/unit/docs/test_docs.py::test_no_such_test`, '
                   '`bench/results/none.json` and '
                   '[a figure](figures/none.png).\n')
    missing = [m for m in missing_references(root) if m not in before]
    assert len(missing) == 4, missing
    assert 'test/test_no_such_file.py' in missing[0]
    assert 'test_no_such_test (no such test)' in missing[1]
    assert 'bench/results/none.json' in missing[2] and 'figures/none.png' in missing[3]


def test_results_files_are_written_without_machine_paths(tmp_path: Path) -> None:
    sys.path.insert(0, str(ROOT / 'bench'))
    try:
        import common
    finally:
        sys.path.remove(str(ROOT / 'bench'))
    import tempfile
    tmp = tempfile.gettempdir()
    raw = {'log': f'{sys.executable} -m x --params-file {tmp}/bench_a1/params.yaml',
           'rows': [f'{ROOT}/bench/results/x.json']}
    assert common.scrub(raw) == {'log': 'python -m x --params-file <tmpdir>/params.yaml',
                                 'rows': ['bench/results/x.json']}
    out = common.write_json('probe', {'settings': {'bag': f'{tmp}/b'}}, out_dir=tmp_path)
    text = out.read_text()
    assert tmp + '/' not in text and str(ROOT) not in text and 'timestamp' not in text
    assert '"cpu_model"' in text and '"logical_cpus"' in text
