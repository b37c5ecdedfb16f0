"""
Random starts against a moving reference: writes docs/convergence.md and its figure.

Run from the repository root: ``python docs/scripts/convergence.py`` (options:
``--starts N``, default 500; ``--out DIR``, default docs). One study per
setting: the paper's setting (no actuator limits) without disturbance, with the
paper's Gaussian and with the truncated one (Assumption 1 holds), and the
package's default limits without and with the Gaussian. ``test/unit/core/test_convergence.py``
imports :func:`study` and :func:`random_starts` from this file.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import math
from pathlib import Path
import sys
import time
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from smc_tracker.core.controllers import ControllerParams  # noqa: E402
from smc_tracker.core.disturbance import DisturbanceParams  # noqa: E402
from smc_tracker.core.limits import LimitParams  # noqa: E402
from smc_tracker.core.references import Circle  # noqa: E402
from smc_tracker.core.simulate import RunSpec, simulate  # noqa: E402

CIRCLE = Circle(radius=2.0, speed=1.0)
T_RUN = 20.0        # [s]
T_TAIL = 1.0        # [s] the window the convergence criterion looks at
POS_TOL = 0.05      # [m]
HEAD_TOL = 0.05     # [rad]
TAIL_SEED_OFFSET = 1_000_000   # disturbance seed of the continuation (a fresh stream)

# (key, title, limits, disturbance: None | distribution)
SETTINGS: tuple[tuple[str, str, str, str | None], ...] = (
    ('off-none', "limits off, no disturbance (the paper's setting)", 'off', None),
    ('off-gaussian', 'limits off, Gaussian N(0, 0.5) (the paper)', 'off', 'gaussian'),
    ('off-truncated', 'limits off, Gaussian truncated to abs(f_i) <= 0.5 (Assumption 1)', 'off',
     'truncated'),
    ('on-none', 'default limits, no disturbance', 'on', None),
    ('on-gaussian', 'default limits, Gaussian N(0, 0.5)', 'on', 'gaussian'),
)


def random_starts(n: int, seed: int = 2026) -> list[tuple[float, float, float]]:
    """Return ``n`` poses uniform in the 10 m disc about the circle centre, any heading."""
    rng = np.random.default_rng(seed)
    rad = 10.0 * np.sqrt(rng.uniform(0.0, 1.0, n))
    ang = rng.uniform(-math.pi, math.pi, n)
    th = rng.uniform(-math.pi, math.pi, n)
    return [(float(r * math.cos(a)), float(r * math.sin(a)), float(h))
            for r, a, h in zip(rad, ang, th)]


def _dist(kind: str | None, seed: int) -> DisturbanceParams:
    if kind is None:
        return DisturbanceParams(enabled=False)
    return DisturbanceParams(seed=seed, distribution=kind)


def study(n: int, limits: str, disturbance: str | None,
          params: ControllerParams | None = None) -> dict[str, Any]:
    """
    Simulate ``n`` random starts (start i has disturbance seed i); classify each one.

    ``smc``, law (21), default gains. The first 19 s run in one batch without a
    record; the last second continues every finite run from its state at 19 s
    against the same circle, phase-shifted, with a fresh disturbance stream (seed
    i + 10^6), recorded. Converged: finite throughout and position error < 5 cm,
    |theta_e| < 0.05 rad at every step of the last second. Returns poses,
    per-start ``outcome`` ('converged', 'diverged', 'not converged'), the
    divergence times and the worst errors over the last second.
    """
    poses = random_starts(n)
    prm = params or ControllerParams()
    prm = prm.with_(limits=LimitParams.experiment() if limits == 'on' else LimitParams.off())
    t0 = time.perf_counter()
    with np.errstate(all='ignore'):
        head = simulate(CIRCLE, [RunSpec(prm, initial_pose=p, disturbance=_dist(disturbance, i))
                                 for i, p in enumerate(poses)], T_RUN - T_TAIL, record=False)
        fin = head.state[:, 0, :]
        alive = np.all(np.isfinite(fin), axis=1) & np.isnan(head.diverged_at)
        om = CIRCLE.speed / CIRCLE.radius
        tail_ref = replace(CIRCLE, phase=CIRCLE.phase + om * (T_RUN - T_TAIL))
        specs = [RunSpec(prm, initial_pose=tuple(map(float, f[:3])) if ok else (0.0, 0.0, 0.0),
                         initial_velocity=tuple(map(float, f[3:])) if ok else (0.0, 0.0),
                         disturbance=_dist(disturbance, i + TAIL_SEED_OFFSET))
                 for i, (f, ok) in enumerate(zip(fin, alive))]
        tail = simulate(tail_ref, specs, T_TAIL)
        pe = np.hypot(tail.signals['xe'], tail.signals['ye'])
        he = np.abs(tail.signals['the'])
        max_pe, max_he = np.nanmax(pe, axis=1), np.nanmax(he, axis=1)
    elapsed = time.perf_counter() - t0
    tail_div = ~np.isnan(tail.diverged_at)
    conv = alive & ~tail_div & (max_pe < POS_TOL) & (max_he < HEAD_TOL)
    div_at = np.where(alive, np.where(tail_div, T_RUN - T_TAIL + tail.diverged_at, np.nan),
                      head.diverged_at)
    outcome = np.where(conv, 'converged', np.where(np.isnan(div_at), 'not converged',
                                                   'diverged'))
    return {'poses': poses, 'outcome': outcome, 'converged': conv, 'diverged_at': div_at,
            'max_pe': np.where(alive, max_pe, np.nan), 'max_he': np.where(alive, max_he, np.nan),
            'elapsed_s': elapsed, 'limits': limits, 'disturbance': disturbance}


def _figure(path: Path, results: dict[str, dict[str, Any]]) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 3, figsize=(15, 10))
    colours = {'converged': '#2ca02c', 'not converged': '#ff7f0e', 'diverged': '#d62728'}
    for ax, (key, title, _lim, _d) in zip(axes.flat, SETTINGS):
        res = results[key]
        p = np.asarray(res['poses'])
        for kind, c in colours.items():
            sel = res['outcome'] == kind
            if kind == 'converged':
                ax.scatter(p[sel, 0], p[sel, 1], s=4, c=c, label=f'{kind} ({sel.sum()})')
            else:
                ax.quiver(p[sel, 0], p[sel, 1], np.cos(p[sel, 2]), np.sin(p[sel, 2]),
                          color=c, scale=25, width=0.004, label=f'{kind} ({sel.sum()})')
        ang = np.linspace(0.0, 2 * math.pi, 200)
        ax.plot(CIRCLE.radius * np.cos(ang), CIRCLE.radius * np.sin(ang), 'k-', lw=1)
        ax.plot([CIRCLE.radius], [0.0], 'k^', ms=6)
        ax.set_aspect('equal')
        ax.set_xlim(-10.5, 10.5)
        ax.set_ylim(-10.5, 10.5)
        ax.set_title(title, fontsize=9)
        ax.legend(loc='upper right', fontsize=7)
        ax.set_xlabel('x [m]')
        ax.set_ylabel('y [m]')
    axes.flat[-1].axis('off')
    fig.suptitle('Start poses of smc, law (21), against a 2 m circle at 1 m/s (triangle: '
                 'its start); arrows: heading of the starts that fail')
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write(out: Path, n: int) -> Path:
    """Run every setting, write ``out/convergence.md`` and ``out/figures/...png``."""
    results = {key: study(n, lim, d) for key, _t, lim, d in SETTINGS}
    fig = out / 'figures' / 'convergence_starts.png'
    _figure(fig, results)
    p0 = ControllerParams()
    lines = [
        '# Random starts against a moving reference (circle)', '',
        f'Made by `python docs/scripts/convergence.py --starts {n}`; do not edit by hand.', '',
        f'- {n} starts, positions uniform in the disc of radius 10 m about the circle centre, '
        'heading uniform in [-pi, pi) (`numpy.random.default_rng(2026)`), at rest.',
        '- Reference: circle of radius 2 m at 1 m/s, centre (0, 0), starting at (2, 0) heading '
        '+y (counter-clockwise): it never reverses.',
        f'- Controller: `smc`, law (21), default gains (lambda = {p0.lambda1:g}); dt = 1 ms; '
        f'{T_RUN:g} s. Disturbances as in `docs/paper.md` section 6 (start i has seed i; '
        'held 10 ms).',
        f'- Converged: finite throughout and position error < {POS_TOL:g} m and |th_e| < '
        f'{HEAD_TOL:g} rad at every control step of the last second ({T_RUN - T_TAIL:g}-'
        f'{T_RUN:g} s). The last second continues each run from its state at '
        f'{T_RUN - T_TAIL:g} s with a fresh disturbance stream (seed i + 10^6), so that '
        f'{n} runs need not be recorded for 20 s.', '',
        '| setting | converged | not converged (finite) | diverged | divergence times [s] '
        '| wall time [s] |', '|---|---|---|---|---|---|']
    for key, title, _lim, _d in SETTINGS:
        r = results[key]
        oc = r['outcome']
        div = r['diverged_at'][oc == 'diverged']
        rng = f'{np.min(div):.2f}–{np.max(div):.2f}' if len(div) else '—'
        lines.append(f'| {title} | {int((oc == "converged").sum())} / {n} | '
                     f'{int((oc == "not converged").sum())} | {int((oc == "diverged").sum())} | '
                     f'{rng} | {r["elapsed_s"]:.1f} |')
    cnt = {key: int((results[key]['outcome'] == 'converged').sum()) for key, *_ in SETTINGS}
    lines += ['', f'With the package\'s limits {cnt["on-none"]} / {n} (no disturbance) and '
              f'{cnt["on-gaussian"]} / {n} (Gaussian) converge; in the paper\'s setting (no '
              f'limits) {cnt["off-none"]}, {cnt["off-gaussian"]} and {cnt["off-truncated"]} / '
              f'{n} (none, Gaussian, truncated). "Converges from any start" is therefore a '
              'property of the limited controller, not of the law; the failing starts are '
              'listed below and drawn here (arrows: their initial heading):', '',
              '![start poses by outcome](figures/convergence_starts.png)', '',
              '## Failing starts', '']
    for key, title, _lim, _d in SETTINGS:
        r = results[key]
        bad = np.flatnonzero(r['outcome'] != 'converged')
        lines += [f'### {title}', '']
        if len(bad) == 0:
            lines += ['None.', '']
            continue
        lines += ['| # | x [m] | y [m] | theta [rad] | outcome | diverged at [s] '
                  '| max pe last 1 s [m] | max abs th_e last 1 s [rad] |',
                  '|---|---|---|---|---|---|---|---|']
        for i in bad:
            x, y, th = r['poses'][i]
            lines.append(f'| {i} | {x:.3f} | {y:.3f} | {th:.3f} | {r["outcome"][i]} | '
                         f'{r["diverged_at"][i]:.3g} | {r["max_pe"][i]:.3g} | '
                         f'{r["max_he"][i]:.3g} |')
        lines.append('')
    path = out / 'convergence.md'
    path.write_text('\n'.join(lines))
    return path


def main(argv: list[str] | None = None) -> int:
    """Command line: ``--starts N --out DIR``."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--starts', type=int, default=500, help='random starts per setting')
    ap.add_argument('--out', default=str(ROOT / 'docs'), help='docs directory')
    args = ap.parse_args(argv)
    if args.starts < 1:
        msg = f'--starts must be an integer >= 1, got {args.starts}'
        raise SystemExit(msg)
    print(f'wrote {write(Path(args.out), args.starts)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
