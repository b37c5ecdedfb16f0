"""Metrics on hand-built arrays (values computed by hand in the comments)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from smc_tracker.core.controllers import ControllerParams
from smc_tracker.core.disturbance import DisturbanceParams
from smc_tracker.core.limits import LimitParams
from smc_tracker.core.metrics import (
    chattering_rms, compute_metrics, control_effort, last_entry_time, METRIC_KEYS,
    metrics_of_run, moving_average, reach_band, reaching_time, rms, SCHEMA_VERSION,
    SEGMENT_KEYS, segment_starts, settling_time, total_variation_rate,
)
from smc_tracker.core.references import condition2
from smc_tracker.core.simulate import RunSpec, simulate

T5 = np.array([0.0, 0.1, 0.2, 0.3, 0.4])
BAND = (0.05, 0.05)
ZERO = (0.0, 0.0, 0.0, 0.0)   # gains that leave the band at its 0.05 floor at any dt


def test_reaching_time_is_the_first_entry_and_last_entry_is_renamed() -> None:
    s1 = np.array([1.0, 0.01, 0.2, 0.02, 0.01])   # dips in at 0.1 s, leaves, back at 0.3 s
    s2 = np.array([0.2, 0.01, 0.01, 0.0, -0.04])
    assert reaching_time(T5, s1, s2, BAND) == pytest.approx(0.1)
    assert last_entry_time(T5, s1, s2, BAND) == pytest.approx(0.3)
    # |s| is compared; the band is inclusive (|s| <= eps)
    assert reaching_time(T5, s1, -s2, BAND) == pytest.approx(0.1)
    assert reaching_time(T5, np.full(5, 0.05), np.zeros(5), BAND) == 0.0
    # measured from the first sample, not from t = 0
    assert reaching_time(T5 + 2.0, s1, s2, BAND) == pytest.approx(0.1)
    # never -> None; out at the last sample -> no last entry
    assert reaching_time(T5, np.ones(5), s2, BAND) is None
    assert last_entry_time(T5, s1, np.array([0.0, 0.0, 0.0, 0.0, 0.06]), BAND) is None
    # a wider band on s1 only
    assert reaching_time(T5, s1, s2, (0.3, 0.05)) == pytest.approx(0.1)
    assert reaching_time(T5, s1, np.array([0.2, 0.2, 0.01, 0.0, 0.0]), (0.3, 0.05)) == \
        pytest.approx(0.2)


def test_reach_band_is_above_the_switching_band() -> None:
    # dt (k + l) = 1e-3 * 5.6 = 5.6e-3 -> the 0.05 floor
    assert reach_band(1e-3) == (0.05, 0.05)
    # 100 Hz: 2 * 0.01 * 5.6 = 0.112 > 0.05
    assert reach_band(0.01) == pytest.approx((0.112, 0.112))
    assert reach_band(0.01, (10.0, 5.0, 0.0, 1.0)) == pytest.approx((0.2, 0.12))
    with pytest.raises(ValueError, match='dt'):
        reach_band(0.0)
    with pytest.raises(ValueError, match='gains'):
        reach_band(0.01, (1.0, -1.0, 0.0, 0.0))


def test_settling_time_position_and_heading() -> None:
    pe = np.array([1.0, 0.04, 0.04, 0.01, 0.0])
    he = np.array([0.0, 0.2, -0.04, 0.04, -0.049])
    assert settling_time(T5, pe, he) == pytest.approx(0.2)   # heading is bad at 0.1 s
    assert settling_time(T5, pe, np.zeros(5)) == pytest.approx(0.1)
    assert settling_time(T5, pe, np.array([0, 0, 0, 0, -0.06])) is None
    assert settling_time(T5, np.array([0, 0, 0, 0, 0.05]), np.zeros(5)) is None  # < is strict


def test_segment_starts_from_velocity_jumps_only() -> None:
    t = np.arange(0.0, 1.0, 0.01)
    ref = np.zeros((len(t), 8))
    ref[:, 0] = t
    ref[:, 4] = np.where(t < 0.3 - 1e-9, 5.0, 1.5)        # v_r step at 0.3 s
    ref[:, 5] = np.where(t < 0.75 - 1e-9, 0.0, -0.5)      # w_r step at 0.75 s
    assert segment_starts(t, ref) == pytest.approx([0.0, 0.3, 0.75])
    # a ramp explained by its acceleration is no jump: v = 2 t, a = 2
    ramp = np.zeros((len(t), 8))
    ramp[:, 4], ramp[:, 6] = 2.0 * t, 2.0
    assert segment_starts(t, ramp) == [0.0]
    assert segment_starts(t, None) == [0.0]


def test_rms_non_uniform_time_stamps() -> None:
    t = np.array([0.0, 1.0, 3.0])
    x = np.array([1.0, 2.0, 3.0])
    # hold weights: 1, 2 and, for the last sample, the median step 1.5
    # rms = sqrt((1 * 1 + 2 * 4 + 1.5 * 9) / 4.5) = sqrt(5)
    assert rms(t, x) == pytest.approx(math.sqrt(5.0), rel=1e-14)
    tu = np.arange(0.0, 10.0, 1.0)
    xu = np.sin(tu)
    tf = np.arange(0.0, 10.0, 0.5)
    assert rms(tf, np.repeat(xu, 2)) == pytest.approx(rms(tu, xu), rel=1e-12)


def test_moving_average_of_held_samples() -> None:
    t = np.arange(0.0, 1.0, 0.01)
    # a constant stays itself, also at the clipped ends
    assert np.allclose(moving_average(t, np.full(len(t), 3.0), 0.1), 3.0)
    # a line is its own centred mean (inside the record)
    ma = moving_average(t, 2.0 * t + 1.0, 0.1)
    inner = (t > 0.06) & (t < 0.93)
    assert np.allclose(ma[inner], 2.0 * t[inner] + 1.0, atol=1e-12)
    # a parabola x = t^2: the mean over [t - h, t + h] is t^2 + h^2 / 3 (exact for the
    # interpolated signal only up to the chords: + dt^2 / 6 per interval -> 1e-4 / 6)
    ma = moving_average(t, t * t, 0.1)
    assert np.allclose(ma[inner], t[inner] ** 2 + 0.05 ** 2 / 3 + 1e-4 / 6, atol=1e-9)
    # alternating every step averages to 0 over an even number (10) of steps
    alt = np.where(np.arange(len(t)) % 2 == 0, 1.0, -1.0)
    assert np.allclose(moving_average(t, alt, 0.1)[inner], 0.0, atol=1e-9)


@pytest.mark.parametrize('dt', [1e-3, 1e-2])
def test_chattering_scores_a_switching_term_by_its_amplitude_at_any_rate(dt: float) -> None:
    """
    A +-A term that flips every step, on top of a slow sine, scores A at 1 kHz and 100 Hz.

    The 0.1 s box removes the 0.5 Hz sine up to 1 - sinc(0.05) = 4e-3 of its
    amplitude; the alternating term averages to exactly 0 over an even number
    of holds, so the high-pass leaves it whole: RMS = A.
    """
    amp = 0.6
    t = np.arange(0.0, 10.0, dt)
    k = np.arange(len(t))
    slow = 2.0 * np.sin(2 * math.pi * 0.5 * t)
    u = slow + amp * np.where(k % 2 == 0, 1.0, -1.0)
    mask = (t > 1.0) & (t < 9.0)
    got = chattering_rms(t, u, mask)
    assert got == pytest.approx(amp, rel=0.02)
    # the slow part alone: 1 - sinc(0.05) = 4.1e-3 of its RMS 2 / sqrt(2): 5.8e-3
    slow_only = chattering_rms(t, slow, mask)
    assert slow_only == pytest.approx((1 - math.sin(0.05 * math.pi) / (0.05 * math.pi))
                                      * math.sqrt(2.0), rel=0.05)
    # the old total variation per second scores 2 A / dt (and the slope of the sine)
    assert total_variation_rate(t, u, 0 * u) == pytest.approx(2 * amp / dt, rel=0.02)
    assert chattering_rms(t, u, np.zeros(len(t), dtype=bool)) is None


def test_control_effort_by_hand() -> None:
    t = np.array([0.0, 1.0, 3.0])
    # weights 1, 2, 1.5: 1 * (1 + 0) + 2 * (4 + 1) + 1.5 * (0 + 4) = 17
    assert control_effort(t, np.array([1.0, 2.0, 0.0]), np.array([0.0, 1.0, 2.0])) == \
        pytest.approx(17.0)


def _two_segment_run() -> dict[str, np.ndarray]:
    """Hand-made run, dt = 0.1 s, a v_r jump at 1.0 s; s enters the band at 0.3 s and 1.2 s."""
    t = np.round(np.arange(0.0, 2.0, 0.1), 10)
    n = len(t)
    ref = np.zeros((n, 8))
    ref[:, 0] = t
    ref[:, 4] = np.where(t < 1.0 - 1e-9, 1.0, 2.0)
    seg1 = t >= 1.0 - 1e-9
    s = np.where(t < 0.3 - 1e-9, 1.0, 0.0) + np.where(seg1 & (t < 1.2 - 1e-9), 1.0, 0.0)
    pe = np.where(t < 0.5 - 1e-9, 1.0, 0.0) + np.where(seg1 & (t < 1.6 - 1e-9), 0.2, 0.0)
    return {'t': t, 'ref': ref, 's': s, 'pe': pe, 'u': np.zeros(n)}


def test_compute_metrics_per_segment_by_hand() -> None:
    r = _two_segment_run()
    z = np.zeros(len(r['t']))
    m = compute_metrics(r['t'], r['pe'], z, z, r['s'], z, r['u'], r['u'], ref=r['ref'],
                        gains=ZERO)
    assert set(METRIC_KEYS) | set(SEGMENT_KEYS) == set(m)
    assert m['schema_version'] == SCHEMA_VERSION
    assert m['control_period_s'] == pytest.approx(0.1)
    # 2 dt (k + l) = 0 -> the 0.05 floor
    assert (m['reach_band_s1'], m['reach_band_s2']) == (0.05, 0.05)
    assert m['segments'] == 2 and m['segments_reached'] == 2
    assert m['segment_starts_s'] == pytest.approx([0.0, 1.0])
    assert m['segment_reaching_times_s'] == pytest.approx([0.3, 0.2])
    assert m['reaching_time_first_entry_s'] == pytest.approx(0.3)
    assert m['worst_segment_reaching_time_s'] == pytest.approx(0.3)
    assert m['mean_segment_reaching_time_s'] == pytest.approx(0.25)
    assert m['last_band_entry_s'] == pytest.approx(1.2)
    # position error < 5 cm from 0.5 s in segment 0, from 1.6 s in segment 1
    assert m['segment_settling_times_s'] == pytest.approx([0.5, 0.6])
    assert m['worst_segment_settling_time_s'] == pytest.approx(0.6)
    assert m['posture_convergence_s'] == pytest.approx(0.5)
    assert m['settling_time_s'] == pytest.approx(1.6)
    # without a reference: one segment
    m1 = compute_metrics(r['t'], r['pe'], z, z, r['s'], z, r['u'], r['u'], gains=ZERO)
    assert m1['segments'] == 1 and m1['worst_segment_reaching_time_s'] == pytest.approx(0.3)


def test_compute_metrics_values() -> None:
    t = np.array([0.0, 1.0, 2.0, 3.0])
    xe = np.array([3.0, 0.3, 0.0, 0.0])
    ye = np.array([4.0, 0.4, 0.03, 0.0])
    the = np.array([0.5, 0.1, -0.01, -0.02])
    s = np.array([1.0, 0.1, 0.0, 0.0])
    u = np.array([1.0, -1.0, 1.0, -1.0])
    m = compute_metrics(t, xe, ye, the, s, s, u, 0 * u, gains=ZERO)
    assert m['finite'] is True and m['diverged_at_s'] is None
    assert m['settling_time_s'] == pytest.approx(2.0)
    assert m['reaching_time_first_entry_s'] == pytest.approx(2.0)
    assert m['final_position_error_m'] == 0.0
    assert m['final_heading_error_rad'] == pytest.approx(0.02)
    assert m['rms_position_error_m'] == pytest.approx(math.sqrt(25.2509 / 4))
    assert m['steady_rms_position_error_m'] == pytest.approx(math.sqrt(0.0009 / 2))
    assert m['u_total_variation_per_s'] == pytest.approx(6.0 / 3.0)


def test_compute_metrics_divergence() -> None:
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    xe = np.array([1.0, 0.5, 0.02, math.nan, math.nan])
    z = np.zeros(5)
    s = np.array([1.0, 0.0, 0.0, 0.0, 0.0])
    m = compute_metrics(t, xe, z, z, s, z, z, z, gains=ZERO)
    assert m['finite'] is False
    assert m['diverged_at_s'] == 3.0
    assert m['final_position_error_m'] == pytest.approx(0.02)   # last finite sample
    # what precedes the divergence is reported, what needs the whole run is not
    assert m['reaching_time_first_entry_s'] == pytest.approx(1.0)
    assert m['posture_convergence_s'] == pytest.approx(2.0)
    assert m['settling_time_s'] is None and m['last_band_entry_s'] is None
    assert m['chattering_rms_u1_m_s2'] is None
    u = np.array([0.0, 1.0, math.inf, 0.0, 0.0])
    m = compute_metrics(t, z, z, z, z, z, u, z, diverged_at=1.5)
    assert m['finite'] is False and m['diverged_at_s'] == 1.5
    m = compute_metrics(t, z, z, z, z, z, z, z, diverged_at=math.nan)
    assert m['finite'] is True and m['diverged_at_s'] is None
    m = compute_metrics(t, np.full(5, math.nan), z, z, z, z, z, z)
    assert m['finite'] is False and m['diverged_at_s'] == 0.0
    assert m['rms_position_error_m'] is None


def _c2(law: str, dt: float) -> dict:
    p = ControllerParams(law=law, limits=LimitParams.off(), dt=dt)
    run = simulate(condition2(), [RunSpec(p, disturbance=DisturbanceParams(enabled=False))],
                   17.0, dt, backend='scalar').run(0)
    return metrics_of_run(run, p)


@pytest.mark.slow
def test_condition2_limits_off_first_entry_and_segments() -> None:
    """Law (21), limits off: first entry < 2 s; a reaching time in each of the 5 segments."""
    m = _c2('proposed', 1e-3)
    assert m['segments'] == 5 and m['segments_reached'] == 5
    assert m['segment_starts_s'] == pytest.approx([0.0, 3.0, 7.7, 10.0, 15.0])
    assert 0.0 < m['reaching_time_first_entry_s'] < 2.0
    # the last entry is the recovery from the step at 15 s, not the reaching time
    assert m['last_band_entry_s'] > 15.0
    assert all(0.0 < r < 1.0 for r in m['segment_reaching_times_s'][1:])


@pytest.mark.slow
def test_power_law_chattering_same_at_1khz_and_100hz() -> None:
    """
    Law (20) switches +-l every step once on the surface (|s|^1.5 is negligible there).

    Both rates must score about l = 0.6 m/s^2 (measured 0.596 and 0.598); the old
    total variation differs by about 10x between them.
    """
    a, b = _c2('power', 1e-3), _c2('power', 1e-2)
    for key in ('chattering_rms_u1_m_s2', 'chattering_rms_u2_rad_s2'):
        assert a[key] == pytest.approx(0.6, rel=0.1) and b[key] == pytest.approx(0.6, rel=0.1)
        assert max(a[key], b[key]) / min(a[key], b[key]) < 1.5
    assert a['u_total_variation_per_s'] / b['u_total_variation_per_s'] > 4.0


def _band_bound(p: ControllerParams) -> float:
    """Largest |s1| of discrete sliding under (21): delta = dt (k R(delta) + l), by iteration."""
    delta = p.dt
    for _ in range(200):
        r = delta ** p.alpha / (p.p + (1.0 - p.p) * math.exp(-p.beta * delta ** p.gamma))
        delta = p.dt * (p.k1 * r + p.l1)
    return delta


@pytest.mark.slow
@pytest.mark.parametrize('dt', [1e-3, 1e-2])
def test_proposed_law_chattering_is_its_switching_amplitude(dt: float) -> None:
    """
    Law (21): the chattering measure equals the switching term's own amplitude, at each dt.

    On the surface sgn(s1) flips every step and u1 = u_eq - (k1 R(s1) + l1) sgn(s1),
    so the high-passed u1 is the switching term: its RMS must equal the RMS of
    k1 R(|s1|) + l1 over the same samples. |s1| stays within the discrete band
    delta = dt (k1 R(delta) + l1), which grows with dt, and R grows with |s1|:
    the amplitude itself is larger at 100 Hz (about 1.96 against 1.16 m/s^2),
    which is why the 1 kHz / 100 Hz ratio of this measure is about 1.7 for (21)
    while it is about 1 for (18) and (20) (issue 13; docs/paper.md section 8).
    """
    p = ControllerParams(law='proposed', limits=LimitParams.off(), dt=dt)
    run = simulate(condition2(), [RunSpec(p, disturbance=DisturbanceParams(enabled=False))],
                   17.0, dt, backend='scalar').run(0)
    t = run.t[:-1]
    s1, u1, r1 = run.signal('s1'), run.signal('u1'), run.signal('r1')
    mask = (t > 4.0) & (t < 7.0)              # inside the second segment, on the surface
    sgn = np.sign(s1[mask])
    assert np.mean(sgn[1:] != sgn[:-1]) > 0.95     # switching every step
    assert np.abs(s1[mask]).max() <= 1.05 * _band_bound(p)
    amplitude = float(np.sqrt(np.mean((p.k1 * r1[mask] + p.l1) ** 2)))
    assert chattering_rms(t, u1, mask) == pytest.approx(amplitude, rel=0.03)
    # R(|s1|) really is larger with the larger band: the amplitude is not l1 alone
    assert amplitude > (1.5 if dt == 1e-2 else 1.05) * p.l1


def test_chattering_window_edges_do_not_depend_on_time_rounding() -> None:
    """The same samples on t = k dt and on t = (k dt rounded to ns): the same chattering."""
    from smc_tracker.core.metrics import compute_metrics
    dt = 0.01
    k = np.arange(1000)
    t_sim = k * dt                                  # 1.1300000000000001, ...
    t_bag = np.round(k * dt * 1e9) / 1e9            # 1.13, ... (a bag's stamp / 1e9)
    assert np.any(t_sim != t_bag)
    rng = np.random.default_rng(3)
    s = np.where(k < 113, 1.0, 0.01)                # enters the band at t = 1.13
    u = rng.normal(size=1000) + np.where(k == 118, 50.0, 0.0)   # a spike on the window edge
    zeros = np.zeros(1000)
    a = compute_metrics(t_sim, zeros, zeros, zeros, s, s, u, u, None)
    b = compute_metrics(t_bag, zeros, zeros, zeros, s, s, u, u, None)
    assert a['chattering_rms_u1_m_s2'] == pytest.approx(b['chattering_rms_u1_m_s2'], rel=1e-9)
