"""
PNG figures of offline runs and recorded runs (matplotlib, Agg backend).

Every function takes :class:`~smc_tracker.core.records.RunRecord` runs (a
simulation's :meth:`~smc_tracker.core.simulate.SimResult.run`, a bag's
``analysis.metrics.as_sim_run``): ``state`` and ``ref`` (in
:class:`~smc_tracker.core.references.Reference` field order) for the paths,
the controller signals (``xe``, ``ye``, ``the``, ``s1``, ``s2``, ``u1``,
``u2``, ``tau_r``, ``tau_l``) against the step times. A diverged run holds
nan after its divergence; matplotlib leaves those samples out, and the
divergence time is marked.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Literal, Sequence

import matplotlib
matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402,I202
import numpy as np  # noqa: E402

from smc_tracker.core.records import RunRecord  # noqa: E402

__all__ = ['plot_xy', 'plot_errors', 'plot_surfaces', 'plot_controls', 'save_run_figures']

_DPI = 110


def _finite_end(run: RunRecord) -> float | None:
    """Divergence time [s] of a run, None if it stayed finite."""
    d = run.diverged_at
    return None if math.isnan(d) else d


def _mark_divergence(ax: Any, run: RunRecord) -> None:
    d = _finite_end(run)
    if d is not None:
        ax.axvline(d, color='r', ls=':', lw=1.0)


def _label(run: RunRecord, lab: str) -> str:
    d = _finite_end(run)
    return lab if d is None else f'{lab} (diverged at {d:.3f} s)'


def _robust_ylim(ax: Any, arrays: Sequence[np.ndarray]) -> None:
    """Keep a blow-up (a diverging run) from flattening the other curves."""
    vals = np.concatenate([a[np.isfinite(a)] for a in arrays]) if arrays else np.zeros(0)
    if len(vals) < 10:
        return
    lo, hi = np.percentile(vals, [0.5, 99.5])
    full = float(np.max(np.abs(vals)))
    span = max(hi - lo, 1e-9)
    if full > max(abs(lo), abs(hi)) + 10.0 * span:
        ax.set_ylim(lo - 0.3 * span, hi + 0.3 * span)


def _save(fig: Any, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    return path


def plot_xy(path: str | Path, runs: Sequence[RunRecord], labels: Sequence[str],
            title: str = '') -> Path:
    """XY paths of ``runs`` (same reference) with the reference path; writes ``path``."""
    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    ref = runs[0].ref
    ax.plot(ref[:, 1], ref[:, 2], 'k--', lw=1.6, label='reference')
    ax.plot(ref[0, 1], ref[0, 2], 'ks', ms=5)
    for run, lab in zip(runs, labels):
        st = run.state
        line, = ax.plot(st[:, 0], st[:, 1], lw=1.2, label=_label(run, lab))
        ax.plot(st[0, 0], st[0, 1], 'o', color=line.get_color(), ms=4)
        fin = np.flatnonzero(np.isfinite(st[:, 0]) & np.isfinite(st[:, 1]))
        if _finite_end(run) is not None and len(fin):
            j = fin[-1]
            ax.plot(st[j, 0], st[j, 1], 'x', color=line.get_color(), ms=8, mew=2)
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    # a diverged path can leave for 1e100 m: frame the reference and the start instead
    pts = [ref[:, 1:3]] + [r.state[:1, :2] for r in runs]
    box = np.concatenate(pts)
    box = box[np.all(np.isfinite(box), axis=1)]
    paths = np.concatenate([r.state[:, :2] for r in runs])
    paths = paths[np.all(np.isfinite(paths), axis=1)]
    adjustable: Literal['box', 'datalim'] = 'datalim'
    if len(box) and len(paths):
        lo, hi = box.min(axis=0), box.max(axis=0)
        span = float(max(np.max(hi - lo), 1.0))
        if np.any(paths.min(axis=0) < lo - 2 * span) or np.any(paths.max(axis=0) > hi + 2 * span):
            ax.set_xlim(lo[0] - 0.3 * span, hi[0] + 0.3 * span)
            ax.set_ylim(lo[1] - 0.3 * span, hi[1] + 0.3 * span)
            adjustable = 'box'
    ax.set_aspect('equal', adjustable=adjustable)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc='best')
    if title:
        ax.set_title(title, fontsize=10)
    return _save(fig, path)


def _time_panels(path: str | Path, run_list: Sequence[RunRecord], labels: Sequence[str],
                 keys: Sequence[str], ylabels: Sequence[str], title: str) -> Path:
    fig, axes = plt.subplots(len(keys), 1, figsize=(7.0, 1.9 * len(keys) + 0.6), sharex=True)
    axes = np.atleast_1d(axes)
    for run, lab in zip(run_list, labels):
        t = run.step_t
        for ax, key in zip(axes, keys):
            ax.plot(t, run.signal(key), lw=0.9, label=_label(run, lab))
    for ax, key in zip(axes, keys):
        _robust_ylim(ax, [r.signal(key) for r in run_list])
    for ax, ylab in zip(axes, ylabels):
        ax.set_ylabel(ylab)
        ax.grid(True, alpha=0.3)
        for run in run_list:
            _mark_divergence(ax, run)
    axes[-1].set_xlabel('t [s]')
    if len(run_list) > 1 or labels[0]:
        axes[0].legend(fontsize=8, loc='best')
    if title:
        axes[0].set_title(title, fontsize=10)
    return _save(fig, path)


def plot_errors(path: str | Path, runs: Sequence[RunRecord], labels: Sequence[str],
                title: str = '') -> Path:
    """Posture errors x_e [m], y_e [m], theta_e [rad] against time; writes ``path``."""
    return _time_panels(path, runs, labels, ('xe', 'ye', 'the'),
                        ('x_e [m]', 'y_e [m]', 'theta_e [rad]'), title)


def plot_surfaces(path: str | Path, runs: Sequence[RunRecord], labels: Sequence[str],
                  title: str = '') -> Path:
    """Sliding surfaces s1 [m/s], s2 [rad/s] against time; writes ``path``."""
    return _time_panels(path, runs, labels, ('s1', 's2'), ('s1 [m/s]', 's2 [rad/s]'), title)


def plot_controls(path: str | Path, runs: Sequence[RunRecord], labels: Sequence[str],
                  title: str = '', torques: bool = True) -> Path:
    """Plot u = (u1 [m/s^2], u2 [rad/s^2]) and the wheel torques [N m]; writes ``path``."""
    keys: tuple[str, ...] = ('u1', 'u2')
    ylabels: tuple[str, ...] = ('u1 [m/s^2]', 'u2 [rad/s^2]')
    if torques:
        keys += ('tau_r', 'tau_l')
        ylabels += ('tau_R [N m]', 'tau_L [N m]')
    return _time_panels(path, runs, labels, keys, ylabels, title)


def save_run_figures(out_dir: str | Path, run: RunRecord, label: str = '',
                     prefix: str = '') -> list[Path]:
    """Write the figures of one run: ``xy``, ``errors``, ``surfaces``, ``controls`` (PNG)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lab = [label]
    return [
        plot_xy(out / f'{prefix}xy.png', [run], [label or 'robot'], title=label),
        plot_errors(out / f'{prefix}errors.png', [run], lab, title=label),
        plot_surfaces(out / f'{prefix}surfaces.png', [run], lab, title=label),
        plot_controls(out / f'{prefix}controls.png', [run], lab, title=label),
    ]
