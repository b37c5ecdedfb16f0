"""Disturbance distributions: the bounded ones meet Assumption 1; seeded streams repeat."""

from __future__ import annotations

import math

import numpy as np
import pytest

from smc_tracker.core.disturbance import DISTRIBUTIONS, DisturbanceParams, DisturbanceSequence

N = 100_000


def _samples(**kw: object) -> np.ndarray:
    return DisturbanceSequence(DisturbanceParams(**kw)).samples(N)  # type: ignore[arg-type]


def _phi(x: float) -> float:
    return 0.5 * (1.0 + math.erf(x / math.sqrt(2.0)))


def test_gaussian_breaks_assumption_1() -> None:
    """With sigma = sqrt(0.5) > l = 0.6: P(|f| > 0.6) = 2 (1 - Phi(0.6 / 0.707)) = 0.396."""
    a = _samples()
    assert np.mean(np.abs(a) > 0.6) == pytest.approx(2 * (1 - _phi(0.6 / math.sqrt(0.5))),
                                                     abs=0.01)
    assert a.std() == pytest.approx(math.sqrt(0.5), rel=0.01)
    # clipping piles the tails onto the bound: P(|f| >= 0.5) = 0.48 of the samples sit on it
    c = _samples(clip=0.5)
    assert np.mean(np.abs(c) == 0.5) == pytest.approx(2 * (1 - _phi(0.5 / math.sqrt(0.5))),
                                                      abs=0.01)


def test_truncated_is_the_gaussian_inside_the_bound() -> None:
    a = _samples(distribution='truncated', bound=0.5)
    assert np.abs(a).max() <= 0.5
    # variance of N(0, s^2) truncated to [-b, b]: s^2 (1 - 2 c phi(c) / (2 Phi(c) - 1)), c = b/s
    s = math.sqrt(0.5)
    c = 0.5 / s
    pdf = math.exp(-c * c / 2) / math.sqrt(2 * math.pi)
    var = s * s * (1 - 2 * c * pdf / (2 * _phi(c) - 1))
    assert a.var() == pytest.approx(var, rel=0.02)
    # no mass piles on the bound
    assert np.mean(np.abs(a) > 0.49) < 0.05


def test_uniform() -> None:
    a = _samples(distribution='uniform', bound=0.4)
    assert np.abs(a).max() <= 0.4
    assert a.var() == pytest.approx(0.4 ** 2 / 3, rel=0.02)


@pytest.mark.parametrize('dist', DISTRIBUTIONS)
def test_stream_does_not_depend_on_how_it_is_drawn(dist: str) -> None:
    p = DisturbanceParams(distribution=dist, seed=3)
    whole = DisturbanceSequence(p).samples(5000)
    parts = DisturbanceSequence(p)
    parts.samples(7)
    parts.samples(2000)
    assert np.array_equal(parts.samples(5000), whole)
    assert not np.array_equal(DisturbanceSequence(DisturbanceParams(distribution=dist, seed=4))
                              .samples(5000), whole)


@pytest.mark.parametrize('kw, field', [
    ({'distribution': 'cauchy'}, 'disturbance.distribution'),
    ({'bound': 0.0}, 'disturbance.bound'),
    ({'bound': math.inf}, 'disturbance.bound'),
])
def test_bad_parameters_name_the_field(kw: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        DisturbanceParams(**kw)
