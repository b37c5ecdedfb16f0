"""
Shared helpers of the benchmarks: machine description, statistics, tables, JSON.

Every bench script imports this module (it puts the repository root on
``sys.path`` so that ``smc_tracker`` imports without installing the package).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import platform
import re
import subprocess
import sys
import tempfile
import time
from typing import Any, Callable, Sequence

REPO = Path(__file__).resolve().parent.parent
RESULTS_DIR = REPO / 'bench' / 'results'
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402


def cpu_model() -> str:
    """Return the CPU model name as lscpu reports it (falls back to /proc/cpuinfo)."""
    try:
        out = subprocess.run(['lscpu'], capture_output=True, text=True, timeout=10,
                             check=False).stdout
        for line in out.splitlines():
            if line.lower().startswith('model name'):
                return line.split(':', 1)[1].strip()
    except (OSError, subprocess.SubprocessError):
        pass
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.lower().startswith('model name'):
                return line.split(':', 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or 'unknown'


def machine_info() -> dict[str, Any]:
    """Describe what the numbers were measured on (CPU, cores, load, Python, numpy)."""
    try:
        load = list(os.getloadavg())
    except OSError:
        load = []
    return {
        'cpu_model': cpu_model(),
        'logical_cpus': os.cpu_count(),
        'load_average_1_5_15': [round(x, 2) for x in load],
        'python': platform.python_version(),
        'implementation': platform.python_implementation(),
        'numpy': np.__version__,
        'platform': platform.platform(),
    }


def percentile_us(samples_ns: Sequence[float] | np.ndarray, q: float) -> float:
    """Return the ``q``-th percentile of durations given in nanoseconds, in microseconds."""
    return float(np.percentile(np.asarray(samples_ns, dtype=float), q)) / 1000.0


def timer_overhead_ns(repeats: int = 20000) -> float:
    """Median cost [ns] of one ``perf_counter_ns`` pair around nothing."""
    pc = time.perf_counter_ns
    out = np.empty(repeats)
    for i in range(repeats):
        t0 = pc()
        t1 = pc()
        out[i] = t1 - t0
    return float(np.median(out))


def best_of(fn: Callable[[], Any], repeats: int) -> tuple[float, list[float]]:
    """
    Run ``fn`` ``repeats`` times; return (min seconds, all seconds).

    The minimum is the least disturbed run on a shared machine; all times are
    kept so that the spread is visible in the JSON.
    """
    times = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times), times


def fmt(x: Any, nd: int = 2) -> str:
    """Format a table cell: floats with ``nd`` significant decimals, others as str."""
    if isinstance(x, bool) or x is None:
        return str(x)
    if isinstance(x, float):
        if not math.isfinite(x):
            return str(x)
        if abs(x) >= 1e6:
            return f'{x:.3e}'
        return f'{x:.{nd}f}'
    return str(x)


def table(headers: Sequence[str], rows: Sequence[Sequence[Any]], nd: int = 2) -> str:
    """Format rows as a GitHub-markdown grid (also readable on a terminal)."""
    cells = [[fmt(c, nd) for c in r] for r in rows]
    widths = [max([len(h)] + [len(r[j]) for r in cells]) for j, h in enumerate(headers)]
    line = '| ' + ' | '.join(h.ljust(w) for h, w in zip(headers, widths)) + ' |'
    sep = '|' + '|'.join('-' * (w + 2) for w in widths) + '|'
    body = ['| ' + ' | '.join(c.ljust(w) for c, w in zip(r, widths)) + ' |' for r in cells]
    return '\n'.join([line, sep, *body])


_TMP = re.compile(re.escape(tempfile.gettempdir().rstrip('/')) + r'/[^\s/\'"]+')


def scrub(obj: Any) -> Any:
    """
    Return ``obj`` with machine paths taken out of every string in it.

    The interpreter becomes ``python``, the repository root goes (paths are
    relative to it) and a temporary directory becomes ``<tmpdir>``: a
    results file names the machine in ``machine`` alone.
    """
    if isinstance(obj, str):
        text = obj.replace(sys.executable, 'python').replace(f'{REPO}/', '')
        return _TMP.sub('<tmpdir>', text)
    if isinstance(obj, dict):
        return {k: scrub(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [scrub(v) for v in obj]
    return obj


def write_json(name: str, data: dict[str, Any], out_dir: Path | None = None) -> Path:
    """Write ``data`` (plus machine info and the command) to ``<out_dir>/<name>.json``."""
    out_dir = RESULTS_DIR if out_dir is None else Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f'{name}.json'
    payload = {'benchmark': name, 'machine': machine_info(),
               'command': ' '.join(['python', *sys.argv]), **data}
    path.write_text(json.dumps(scrub(payload), indent=2, sort_keys=False) + '\n')
    return path


def profile_top(fn: Callable[[], Any], top: int = 15) -> list[dict[str, Any]]:
    """Profile ``fn`` once with cProfile; return the ``top`` functions by own (internal) time."""
    import cProfile
    import pstats

    prof = cProfile.Profile()
    prof.enable()
    fn()
    prof.disable()
    st = pstats.Stats(prof)
    total = sum(v[2] for v in st.stats.values()) or 1.0  # type: ignore[attr-defined]
    rows = []
    items = st.stats.items()  # type: ignore[attr-defined]
    for (file, line, func), (_cc, nc, tt, ct, _callers) in items:
        rows.append({'function': f'{Path(file).name}:{line}({func})', 'calls': int(nc),
                     'tottime_s': float(tt), 'cumtime_s': float(ct),
                     'share_of_total': float(tt) / total})
    rows.sort(key=lambda r: -r['tottime_s'])
    return rows[:top]
