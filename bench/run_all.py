"""
Run every ``bench/bench_*.py``: one command for all benchmarks.

Each benchmark runs in its own Python process (so that one cannot disturb
another's timing or imports), prints its tables and writes its JSON to the
results directory; this script then writes ``run_all.json`` with the exit
code and wall time of each. A benchmark script must accept ``--quick`` and
``--out-dir DIR``.

Run: ``python bench/run_all.py [--quick] [--only NAME ...] [--out-dir DIR]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import subprocess
import sys
import time

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # type: ignore[import-not-found]  # noqa: E402

BENCH_DIR = Path(__file__).resolve().parent


def discover(only: list[str] | None = None) -> list[Path]:
    """Return the benchmark scripts, sorted; ``only`` filters by name (``bench_`` optional)."""
    found = sorted(BENCH_DIR.glob('bench_*.py'))
    if not only:
        return found
    want = {o.removeprefix('bench_').removesuffix('.py') for o in only}
    return [p for p in found if p.stem.removeprefix('bench_') in want]


def main(argv: list[str] | None = None) -> int:
    """Run the benchmarks; the exit code is 0 only if every one succeeded."""
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='tiny configurations (smoke test)')
    ap.add_argument('--only', nargs='*', default=None, help='benchmark names to run')
    ap.add_argument('--out-dir', type=Path, default=common.RESULTS_DIR, help='JSON directory')
    ap.add_argument('--timeout', type=float, default=270.0, help='seconds per benchmark')
    a = ap.parse_args(argv)
    scripts = discover(a.only)
    if not scripts:
        print('no benchmark matched', file=sys.stderr)
        return 2
    summary = []
    t_all = time.perf_counter()
    for script in scripts:
        cmd = [sys.executable, str(script), '--out-dir', str(a.out_dir)]
        if a.quick:
            cmd.append('--quick')
        print(f'\n# {script.name}', flush=True)
        t0 = time.perf_counter()
        try:
            rc = subprocess.run(cmd, timeout=a.timeout, check=False).returncode
        except subprocess.TimeoutExpired:
            rc = -1
            print(f'{script.name}: timed out after {a.timeout:.0f} s', file=sys.stderr)
        summary.append({'script': script.name, 'returncode': rc,
                        'wall_s': time.perf_counter() - t0})
    total = time.perf_counter() - t_all
    path = common.write_json('run_all', {'quick': a.quick, 'benchmarks': summary,
                                         'total_wall_s': total}, a.out_dir)
    print('\n## Summary')
    print(common.table(['benchmark', 'exit', 'wall s'],
                       [[s['script'], s['returncode'], s['wall_s']] for s in summary]))
    print(f'total {total:.1f} s; wrote {path}')
    return 0 if all(s['returncode'] == 0 for s in summary) else 1


if __name__ == '__main__':
    sys.exit(main())
