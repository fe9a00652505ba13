"""The paired bootstrap of a Frechet distance's change: its moments and distance against the direct
formulas, and its intervals on draws whose change is known."""

from __future__ import annotations

import numpy as np
import pytest

from ohgesture.metrics import MetricError, RealGaussian, UnitMoments, frechet_distance, paired_change_interval


def units(rng: np.random.Generator, count: int = 24, rows: int = 60, spread: float = 0.4) -> list[np.ndarray]:
    """Units of 3-d rows, each unit with its own offset: the seed-to-seed noise of pooled samples."""
    return [rng.normal(size=3) * spread + rng.normal(size=(rows, 3)) for _ in range(count)]


def test_pooled_moments_equal_the_moments_of_the_rows_concatenated():
    rng = np.random.default_rng(0)
    parts = [rng.normal(size=(n, 4)) for n in (5, 9, 7)]
    mean, cov = UnitMoments.of(parts).gaussian(np.array([1, 0, 2]))  # picks 0, 2, 2
    rows = np.concatenate([parts[0], parts[2], parts[2]])
    np.testing.assert_allclose(mean, rows.mean(0), atol=1e-12)
    np.testing.assert_allclose(cov, np.cov(rows, rowvar=False), atol=1e-12)


def test_distance_to_the_real_gaussian_equals_the_frechet_distance():
    rng = np.random.default_rng(1)
    real = rng.normal(size=(500, 6)) @ rng.normal(size=(6, 6))
    generated = rng.normal(size=(400, 6)) @ rng.normal(size=(6, 6)) + 0.5
    mean, cov = UnitMoments.of([generated]).gaussian(np.array([1]))
    expected = frechet_distance(real, generated)
    assert RealGaussian(real).distance(mean, cov) == pytest.approx(expected, rel=1e-8)


def test_one_dimensional_distance_is_worked_out_by_hand():
    """Between N(m1, s1^2) and N(m2, s2^2) the distance is (m1 - m2)^2 + (s1 - s2)^2."""
    real = np.array([[-1.0], [1.0]])  # mean 0, unbiased variance 2
    distance = RealGaussian(real).distance(np.array([3.0]), np.array([[8.0]]))
    assert distance == pytest.approx(9.0 + (np.sqrt(2) - np.sqrt(8)) ** 2)


def test_identical_settings_change_by_nothing():
    rng = np.random.default_rng(2)
    drawn = units(rng)
    assert paired_change_interval(rng.normal(size=(2000, 3)), drawn, drawn, resamples=200) == (0.0, 0.0)


def test_pairing_narrows_the_interval_of_a_known_shift():
    """The candidate moves every row by 0.15: paired, the interval holds the whole sample's change and
    not 0; the same shift on other draws (unpaired) gives an interval over twice as wide."""
    rng = np.random.default_rng(3)
    real = rng.normal(size=(5000, 3))
    reference = units(rng)
    shifted = [u + 0.15 for u in reference]
    low, high = paired_change_interval(real, reference, shifted, resamples=400)
    whole = RealGaussian(real)
    everything = np.ones(len(reference))
    before = whole.distance(*UnitMoments.of(reference).gaussian(everything))
    after = whole.distance(*UnitMoments.of(shifted).gaussian(everything))
    assert 0 < low <= (after - before) / before <= high

    others = [u + 0.15 for u in units(rng)]
    unpaired_low, unpaired_high = paired_change_interval(real, reference, others, resamples=400)
    assert unpaired_high - unpaired_low > 2 * (high - low)


def test_draws_of_the_same_setting_give_an_interval_around_zero():
    rng = np.random.default_rng(4)
    real = rng.normal(size=(5000, 3))
    low, high = paired_change_interval(real, units(rng), units(rng), resamples=400)
    assert low < 0 < high


def test_unpaired_lists_and_bad_levels_are_refused():
    rng = np.random.default_rng(5)
    drawn = units(rng, count=4)
    with pytest.raises(MetricError, match="same units on both sides"):
        paired_change_interval(rng.normal(size=(50, 3)), drawn, drawn[:3])
    with pytest.raises(MetricError, match="level"):
        paired_change_interval(rng.normal(size=(50, 3)), drawn, drawn, level=1.5)
    with pytest.raises(MetricError, match="at least 2 units"):
        paired_change_interval(rng.normal(size=(50, 3)), drawn[:1], drawn[:1])
    with pytest.raises(MetricError, match="features per row"):
        UnitMoments.of([np.zeros((3, 2)), np.zeros((3, 4))])
