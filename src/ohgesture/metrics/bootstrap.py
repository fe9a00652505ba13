"""How sure a change in Frechet distance is: a paired bootstrap over the units (e.g. seeds) that two
generators were scored on.

Two sampler settings run from the same initial noise per seed make samples that are alike seed by
seed, so the change of their distances to the real set varies far less than either distance does from
one set of seeds to another. Resampling the seeds with replacement, the same picks for both settings
(Efron and Tibshirani 1993, ch. 13, the percentile interval), gives an interval for the relative change
that the seed-to-seed noise of each distance alone would hide.

Each resample pools its units' rows; rather than concatenating them again, every unit's row count, sum
and sum of outer products are kept once (``UnitMoments``), and the real set's covariance root is taken
once (``RealGaussian``), so that a resample costs two (D, D) products and one symmetric eigensolve.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ohgesture.metrics.errors import MetricError, finite_array


@dataclass(frozen=True)
class UnitMoments:
    """Per unit: the number of rows, their sum and the sum of their outer products."""

    counts: np.ndarray  # (U,)
    sums: np.ndarray  # (U, D)
    products: np.ndarray  # (U, D, D)

    @classmethod
    def of(cls, units: Sequence) -> UnitMoments:
        """The moments of each unit's rows (N_u, D)."""
        rows = [finite_array(f"unit {i}", unit, ndim=2) for i, unit in enumerate(units)]
        if len({r.shape[1] for r in rows}) > 1:
            raise MetricError("the units have different numbers of features per row")
        return cls(np.array([len(r) for r in rows], dtype=np.float64),
                   np.stack([r.sum(0) for r in rows]), np.stack([r.T @ r for r in rows]))

    def gaussian(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean (D,) and unbiased covariance (D, D) of the units' rows pooled, unit ``u`` counted
        ``times[u]`` times (U,) (a resample's picks, counted)."""
        times = np.asarray(times, dtype=np.float64)
        count = times @ self.counts
        mean = times @ self.sums / count
        scatter = np.tensordot(times, self.products, 1) - count * np.outer(mean, mean)
        return mean, scatter / (count - 1)


class RealGaussian:
    """The Gaussian of the real rows (N, D), with its covariance's square root taken once."""

    def __init__(self, rows) -> None:
        rows = finite_array("the real set", rows, ndim=2)
        self.mean = rows.mean(0)
        self.cov = np.atleast_2d(np.cov(rows, rowvar=False))
        values, vectors = np.linalg.eigh(self.cov)
        self.root = (vectors * np.sqrt(np.clip(values, 0, None))) @ vectors.T  # (D, D) symmetric

    def distance(self, mean: np.ndarray, cov: np.ndarray) -> float:
        """The Frechet distance to the Gaussian (mean, cov), as :func:`frechet_distance` defines it.

        ``Tr((S_r S_g)^(1/2)) = Tr((S_r^(1/2) S_g S_r^(1/2))^(1/2))``: both products have the same
        eigenvalues, and the second is symmetric positive semi-definite, so its root's trace is the sum
        of the square roots of its eigenvalues.
        """
        values = np.linalg.eigvalsh(self.root @ cov @ self.root)
        difference = self.mean - mean
        trace_root = np.sqrt(np.clip(values, 0, None)).sum()
        return max(float(difference @ difference + np.trace(self.cov) + np.trace(cov) - 2 * trace_root), 0.0)


def resampled_distances(real, units: Sequence, *, resamples: int = 1000, seed: int = 0) -> np.ndarray:
    """The Frechet distance (resamples,) to ``real`` (N, D) of the pooled rows of ``len(units)`` units
    picked with replacement, per resample. The same ``seed`` and number of units give the same picks,
    so the distances of two settings scored on the same units (unit ``u`` from the same draw, e.g.
    seed ``u``) are paired resample by resample."""
    if len(units) < 2:
        raise MetricError(f"a bootstrap needs at least 2 units, not {len(units)}")
    target, moments = RealGaussian(real), UnitMoments.of(units)
    picks = np.random.default_rng(seed).integers(0, len(units), size=(resamples, len(units)))
    return np.array([target.distance(*moments.gaussian(np.bincount(pick, minlength=len(units))))
                     for pick in picks])


def change_interval(reference: np.ndarray, candidate: np.ndarray, level: float = 0.9) -> tuple[float, float]:
    """The percentile interval at ``level`` of the relative change (d_c - d_r) / d_r over paired
    resamples (two :func:`resampled_distances` with the same seed)."""
    if reference.shape != candidate.shape:
        raise MetricError(f"paired resamples need the same count on both sides, not {len(reference)} and "
                          f"{len(candidate)}")
    if not 0 < level < 1:
        raise MetricError(f"the interval's level must lie between 0 and 1, not {level}")
    tail = (1 - level) / 2
    low, high = np.quantile((candidate - reference) / reference, [tail, 1 - tail])
    return float(low), float(high)


def paired_change_interval(real, reference: Sequence, candidate: Sequence, *, resamples: int = 1000,
                           level: float = 0.9, seed: int = 0) -> tuple[float, float]:
    """The percentile interval at ``level`` of the relative change of the Frechet distance to ``real``
    from the ``reference`` units' rows to the ``candidate`` units' rows, each resample picking the same
    units for both (unit ``u`` of both lists must come from the same draw)."""
    if len(reference) != len(candidate):
        raise MetricError(f"a paired bootstrap needs the same units on both sides; got {len(reference)} and "
                          f"{len(candidate)}")
    return change_interval(resampled_distances(real, reference, resamples=resamples, seed=seed),
                           resampled_distances(real, candidate, resamples=resamples, seed=seed), level)
