"""
The robot's dynamics identified from recorded torque-mode runs: least squares on model (7).

From the commands (``wheel_torques``) and the odometry of a bag
(:func:`read_series`), :func:`estimate` fits, over windows of the runs, the
regressors of the reduced model (7) with joint friction (docs/design.md,
"Identifying the physical robot")::

    int tau_j dt = (r/2) m dv +- (r/(2b)) I dw + c int phi_j dt + f_c int sgn(phi_j) dt

(j = right, left; phi_j = (v +- b w) / r the wheel speeds from the odometry;
dv, dw the change of v and w over the window), with the torques shifted by
the command-to-motion delay found by a search over the delay (the one of
least residual). It gives the effective mass m and yaw inertia I, the viscous
c and Coulomb f_c friction of each wheel, the delay and 95 % confidence
intervals; a motion that does not excite a parameter is refused
(BadInputError naming what is missing). :func:`write_params_file` writes the
``smc_controller`` params file of an estimate, :func:`residual_figure` its
residuals. ``smc-tracker identify`` (:mod:`smc_tracker.cli.identify`) is the
command.
"""


from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Sequence

import numpy as np

from smc_tracker.errors import BadBagError, BadInputError

__all__ = ['Series', 'Estimate', 'estimate', 'read_series', 'PARAMETERS', 'UNITS',
           'write_params_file', 'residual_figure']

PARAMETERS = ('mass', 'inertia', 'viscous', 'coulomb')
UNITS = {'mass': 'kg', 'inertia': 'kg m^2', 'viscous': 'N m s/rad', 'coulomb': 'N m',
         'delay': 's'}
# what a parameter needs the motion to contain (the refusal names it)
NEEDS = {'mass': 'changes of the linear velocity v (linear accelerations)',
         'inertia': 'changes of the angular velocity w (angular accelerations)',
         'viscous': 'wheel speeds that vary independently of the accelerations',
         'coulomb': 'wheel speeds of both signs or of varied size'}
Z95 = 1.959964             # two-sided 95 % normal quantile
MAX_REL_CI = 0.05          # a mass or inertia known worse than this (95 % half-width) is refused
MIN_WINDOWS = 20


@dataclass(frozen=True)
class Series:
    """One run: odometry stamps with velocities, and the torque answering each stamp."""

    t: np.ndarray          # (N,) [s] odometry stamps
    v: np.ndarray          # (N,) [m/s]
    w: np.ndarray          # (N,) [rad/s]
    tau: np.ndarray        # (N, 2) [N m] right, left: the command answering stamp k (nan: none)
    name: str = ''


@dataclass(frozen=True)
class Estimate:
    """The identified parameters, their 95 % half-widths and the fit's residuals."""

    values: dict[str, float]         # PARAMETERS and 'delay'
    ci95: dict[str, float]           # half-widths, same keys
    windows: int
    residuals: np.ndarray            # (2 W,) [N m s] per window and wheel
    window_t: np.ndarray             # (W,) [s] window centres
    delays: np.ndarray               # the searched delays [s]
    ssr: np.ndarray                  # residual sum of squares at each


def _window_rows(s: Series, r: float, b: float, delay: float, window: float,
                 min_speed: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Regressor rows X (2W, 4), targets y (2W,), window centres (W,) of one run."""
    ok = np.isfinite(s.tau).all(axis=1)
    n = int(np.argmin(ok)) if not ok.all() else len(s.t)   # the commands up to the first gap
    if n < 3:
        return np.zeros((0, 4)), np.zeros(0), np.zeros(0)
    per = float(np.median(np.diff(s.t[:n])))
    # torque k is held over [t_k, t_k+1): its cumulative integral at the knots
    knots = s.t[:n + 1] if n < len(s.t) else np.append(s.t, s.t[-1] + per)
    tau = s.tau[:n]
    cum = np.vstack([np.zeros((1, 2)), np.cumsum(tau * np.diff(knots)[:, None], axis=0)])
    t = s.t[:min(n + 1, len(s.t))]
    v, w = s.v[:len(t)], s.w[:len(t)]
    phi = np.stack([(v + b * w) / r, (v - b * w) / r], axis=1)     # [rad/s]
    m = max(2, int(round(window / per)))
    i = np.arange(0, len(t) - m, m)          # the windows [t_i, t_j], j = i + m
    j = i + m
    if len(i) == 0:
        return np.zeros((0, 4)), np.zeros(0), np.zeros(0)
    t0, t1 = t[i] - delay, t[j] - delay
    # a wheel near rest in a window: Coulomb friction sticks, the model does not hold
    slow = np.minimum(np.minimum.reduceat(np.abs(phi[:j[-1]]), i, axis=0), np.abs(phi[j]))
    keep = (t0 >= knots[0]) & (t1 <= knots[-1]) & (np.min(slow, axis=1) >= min_speed)
    i, j, t0, t1 = i[keep], j[keep], t0[keep], t1[keep]
    dt = np.diff(t)[:, None]
    # the trapezoid integrals of phi [rad] and of sign(phi) [s] over each window
    integ = _cumulative_trapezoid(phi, dt)
    sgn = _cumulative_trapezoid(np.sign(phi), dt)
    integ, sgn = integ[j] - integ[i], sgn[j] - sgn[i]
    itau = np.stack([np.interp(t1, knots, cum[:, k]) - np.interp(t0, knots, cum[:, k])
                     for k in range(2)], axis=1)                   # [N m s]
    dv, dw = v[j] - v[i], w[j] - w[i]
    rows = np.empty((len(i), 2, 4))
    for k, side in ((0, 1.0), (1, -1.0)):
        rows[:, k] = np.stack([0.5 * r * dv, side * 0.5 * r / b * dw, integ[:, k], sgn[:, k]],
                              axis=1)
    return rows.reshape(-1, 4), itau.reshape(-1), 0.5 * (t[i] + t[j])


def _cumulative_trapezoid(f: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """Return the trapezoid integral of ``f`` (N, 2) from its first sample to each (N, 2)."""
    out = np.zeros_like(f, dtype=float)
    np.cumsum(0.5 * (f[1:] + f[:-1]) * dt, axis=0, out=out[1:])
    return out


def _fit(runs: Sequence[Series], r: float, b: float, delay: float, window: float,
         min_speed: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    parts = [_window_rows(s, r, b, delay, window, min_speed) for s in runs]
    x = np.vstack([p[0] for p in parts])
    y = np.concatenate([p[1] for p in parts])
    c = np.concatenate([p[2] for p in parts])
    if len(y) < 2 * MIN_WINDOWS:
        return x, y, c, np.full(4, np.nan)
    theta, *_ = np.linalg.lstsq(x, y, rcond=None)
    return x, y, c, theta


def estimate(runs: Sequence[Series], wheel_radius: float, half_axle: float,
             window: float = 0.2, min_speed: float = 1.0, max_delay: float = 0.1,
             delay_step: float = 0.001) -> Estimate:
    """
    Least squares over every run's windows (module text); BadInputError when unidentifiable.

    ``window`` [s] the integration window; ``min_speed`` [rad/s] windows
    with a wheel slower than this are left out; the delay is searched over
    ``[0, max_delay]`` [s] in ``delay_step``.
    """
    r, b = wheel_radius, half_axle
    delays = np.arange(0.0, max_delay + 0.5 * delay_step, delay_step)
    ssr = np.full(len(delays), np.inf)
    for i, d in enumerate(delays):
        x, y, _, th = _fit(runs, r, b, float(d), window, min_speed)
        if np.isfinite(th).all():
            ssr[i] = float(np.sum((y - x @ th) ** 2))
    if not np.isfinite(ssr).any():
        x, y, _, _ = _fit(runs, r, b, 0.0, window, min_speed)
        msg = (f'too little motion to identify: {len(y) // 2} windows of {window} s with both '
               f'wheels faster than {min_speed} rad/s and torque commands, {MIN_WINDOWS} needed '
               '(record an excitation: --trajectory excite, torque mode)')
        raise BadInputError(msg)
    best = int(np.argmin(ssr))
    d = float(delays[best])
    x, y, c, th = _fit(runs, r, b, d, window, min_speed)
    res = y - x @ th
    dof = max(1, len(y) - 4)
    sigma2 = float(res @ res) / dof
    xtx = x.T @ x
    try:
        cov = sigma2 * np.linalg.inv(xtx)
    except np.linalg.LinAlgError:
        cov = np.full((4, 4), np.inf)
    half = Z95 * np.sqrt(np.abs(np.diag(cov)))
    # the delay: every searched delay whose residual is not significantly worse (F test, 95 %)
    inside = delays[ssr <= ssr[best] * (1.0 + 3.84 / dof)]
    d_half = float(max(d - inside.min(), inside.max() - d, 0.5 * delay_step))
    values = {n: float(v) for n, v in zip(PARAMETERS, th)}
    ci = {n: float(h) for n, h in zip(PARAMETERS, half)}
    values['delay'], ci['delay'] = d, d_half
    _check_excitation(x, values, ci)
    return Estimate(values, ci, len(c), res, c, delays, ssr)


def _check_excitation(x: np.ndarray, values: dict[str, float], ci: dict[str, float]) -> None:
    """Refuse a fit whose mass or inertia is unknown, or whose regressors are collinear."""
    norms = np.linalg.norm(x, axis=0)
    missing = [PARAMETERS[k] for k in range(4) if not norms[k] > 0.0]
    if not missing:
        xn = x / norms
        try:
            vif = np.diag(np.linalg.inv(xn.T @ xn))
        except np.linalg.LinAlgError:
            vif = np.full(4, np.inf)
        missing = [PARAMETERS[k] for k in range(4) if not vif[k] < 1e3]
    for name in ('mass', 'inertia'):
        val, h = values[name], ci[name]
        if name not in missing and not (val > 0.0 and h <= MAX_REL_CI * val):
            missing.append(name)
    if missing:
        what = '; '.join(f'{n} needs {NEEDS[n]}' for n in missing)
        got = ', '.join(f'{n} = {values[n]:.4g} +- {ci[n]:.2g}' for n in PARAMETERS)
        msg = (f'the runs do not excite {", ".join(missing)}: {what} (fit: {got}); record an '
               'excitation run: --trajectory excite, torque mode')
        raise BadInputError(msg)


def read_series(bag: str | Path, odom: str = 'odom', command: str = 'wheel_torques') -> Series:
    """Read the odometry and the torque commands of a bag; BadBagError naming what is missing."""
    from smc_tracker.interface import ARRAY_TYPE, ODOM_TYPE, STAMP_LABEL
    from smc_tracker.bag.access import bag_topics, make_typestore, match_topic, open_reader
    reader = open_reader(bag)
    try:
        topics = bag_topics(reader)
        names = list(topics)
        counts = {c.topic: c.msgcount for c in reader.connections}
        missing = []
        ot = match_topic(odom, names)
        ct = match_topic(command, names)
        if ot is None or not counts.get(ot, 0):
            missing.append(f'{odom} ({ODOM_TYPE})')
        if ct is None or not counts.get(ct, 0):
            missing.append(f'{command} ({ARRAY_TYPE}, torque mode)')
        if missing:
            have = ', '.join(f'{t} ({n})' for t, n in sorted(counts.items())) or 'none'
            msg = (f'bag {str(bag)!r} lacks {" and ".join(missing)}: identify needs the '
                   f'odometry and the wheel torque commands; its topics: {have}')
            raise BadBagError(msg)
        assert ot is not None and ct is not None
        for topic, want in ((ot, ODOM_TYPE), (ct, ARRAY_TYPE)):
            if topics[topic] != want:
                msg = (f'topic {topic!r} of bag {str(bag)!r} has type {topics[topic]}, '
                       f'expected {want}')
                raise BadBagError(msg)
        store = make_typestore([c for c in reader.connections if c.topic in (ot, ct)])
        conns = [c for c in reader.connections if c.topic in (ot, ct)]
        od: dict[int, tuple[float, float]] = {}
        cmd: dict[int, tuple[float, float]] = {}
        for conn, _ts, raw in reader.messages(connections=conns):
            msg = store.deserialize_cdr(raw, conn.msgtype)
            if conn.topic == ot:
                st = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
                od[st] = (float(msg.twist.twist.linear.x), float(msg.twist.twist.angular.z))
                continue
            dims = list(msg.layout.dim)
            stamp = next((int(d.label[len(STAMP_LABEL):]) for d in dims[1:]
                          if d.label.startswith(STAMP_LABEL)), None)
            if stamp is None or len(msg.data) < 2:
                continue   # not an answer to an odometry stamp (a stop)
            order = dims[0].label.split(',') if dims and dims[0].label else ['right', 'left']
            by = dict(zip(order, (float(msg.data[0]), float(msg.data[1]))))
            if stamp not in cmd:   # the first answer to a stamp is the one applied
                cmd[stamp] = (by.get('right', math.nan), by.get('left', math.nan))
    finally:
        reader.close()
    stamps = sorted(od)
    if not cmd or not set(cmd) & set(stamps):
        msg = (f'bag {str(bag)!r}: no {command} message carries the stamp of an odometry '
               'message (stamp_ns label); identify needs the command answering each odometry')
        raise BadBagError(msg)
    t = np.array(stamps, dtype=float) * 1e-9
    vw = np.array([od[s] for s in stamps])
    tau = np.array([cmd.get(s, (math.nan, math.nan)) for s in stamps])
    first = int(np.argmax(np.isfinite(tau).all(axis=1)))
    return Series(t[first:], vw[first:, 0], vw[first:, 1], tau[first:], str(bag))


def write_params_file(path: str | Path, est: Estimate, wheel_radius: float, half_axle: float,
                      sources: Sequence[str], implied: dict[str, float] | None = None) -> None:
    """
    Write the ``smc_controller`` params file of an estimate.

    Mass, inertia and the joint friction (clipped at 0: a negative friction
    estimate is noise, not a motor) as parameters, the delay in a comment.
    """
    v, h = est.values, est.ci95
    lines = ['# Identified by smc-tracker identify from: ' + ', '.join(sources),
             f'# least squares over {est.windows} windows; 95 % confidence intervals:']
    for n in (*PARAMETERS, 'delay'):
        lines.append(f'#   {n:8s} = {v[n]:.6g} +- {h[n]:.2g} {UNITS[n]}')
    if implied:
        lines.append('# the model the runs came from implies: ' + ', '.join(
            f'{k} = {val:.6g}' for k, val in implied.items()))
    lines += ['smc_controller:', '  ros__parameters:',
              f'    robot.mass: {v["mass"]!r}',
              f'    robot.inertia: {v["inertia"]!r}',
              f'    robot.friction_viscous: {max(0.0, v["viscous"])!r}',
              f'    robot.friction_coulomb: {max(0.0, v["coulomb"])!r}',
              f'    robot.wheel_radius: {float(wheel_radius)!r}',
              f'    robot.half_axle: {float(half_axle)!r}', '']
    Path(path).write_text('\n'.join(lines))


def residual_figure(est: Estimate, path: str) -> None:
    """Write the residuals per window and the residual over the searched delays (PNG)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6))
    res = est.residuals.reshape(-1, 2)
    a1.plot(est.window_t, res[:, 0], '.', label='right wheel')
    a1.plot(est.window_t, res[:, 1], '.', label='left wheel')
    a1.set_xlabel('window centre [s]')
    a1.set_ylabel('residual of int tau dt [N m s]')
    a1.legend()
    a1.grid(True)
    fin = np.isfinite(est.ssr)
    a2.plot(est.delays[fin] * 1e3, est.ssr[fin])
    a2.axvline(est.values['delay'] * 1e3, color='k', ls='--')
    a2.set_xlabel('command-to-motion delay [ms]')
    a2.set_ylabel('residual sum of squares')
    a2.grid(True)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
