"""Dynamic thresholding of the x0 estimate at sampling (Saharia et al. 2022, Imagen, Sec. 2.3), to the
scale the posterior mean has at each noise level.

An eps (or v) model's x0 estimate ``(x_t - sqrt(1 - abar) eps_hat) / sqrt(abar)`` carries the network's
error times sqrt((1 - abar) / abar), about 157 at the noisiest step of the linear schedule: a small
model's estimates there are many times larger than any data, and deterministic samplers (DDIM) carry
them into diverging samples. Imagen's remedy, for data in [-1, 1]: per sample, s = the p-th percentile
of |x0_hat|, s = max(s, 1), x0_hat clipped to [-s, s] and divided by s. For standardised data with no
hard range, ``bound`` takes the place of 1: the same percentile of the training data's |x0|, so an
estimate that looks like the data is left (almost) alone and an exploded one is scaled back to it.

Given the step's alpha_bar, the bound shrinks with the noise (ours): what the sampler steps with is an
estimate of the posterior mean E[x0 | x_t], and for standardised (unit-variance) Gaussian data that is
``sqrt(abar) x_t``, of ``sqrt(abar)`` times the data's scale (the Wiener filter; for any data of unit
covariance the same to first order in the SNR, so exact where the bound matters, at high noise). A
fixed bound cannot tell an estimate from an error scaled back to the data's size: at t 500-750 of 1000
a tiny eps model's estimate is mostly white noise of about the data's amplitude, and DDIM, being
deterministic, keeps it to the end (tests/test_learning.py; docs/models.md has the measurements).
At moderate noise the posterior mean of data far from Gaussian can be larger than sqrt(abar) times the
data's (the Gaussian's is the smallest: its linear estimate errs most), so there a right estimate may be
scaled down a little; the pipeline thresholds only eps and v models, whose estimates need it.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor


@dataclass(frozen=True)
class DynamicThreshold:
    """``percentile`` p in (0, 1] (Imagen: 0.995) and ``bound`` > 0, the data's own p-th percentile."""

    percentile: float = 0.995
    bound: float = 1.0

    def __post_init__(self) -> None:
        if not 0 < self.percentile <= 1:
            raise ValueError(f"percentile must be in (0, 1], got {self.percentile}")
        if not self.bound > 0:
            raise ValueError(f"bound must be positive, got {self.bound}")

    def __call__(self, x0: Tensor, alphas_cumprod: Tensor | None = None) -> Tensor:
        """x0 (B, ...) -> clip(x0, -s, s) * b / s with s = max(b, quantile_p |x0|) per sample, where b is
        ``bound``, or ``bound * posterior_scale(alphas_cumprod)`` given each sample's alpha_bar (B,)."""
        level = torch.quantile(x0.detach().flatten(1).abs().float(), self.percentile, dim=1)  # (B,)
        bound = torch.full_like(level, self.bound)
        if alphas_cumprod is not None:
            bound = bound * posterior_scale(alphas_cumprod.to(level))
        s = torch.maximum(level, bound)
        per_sample = lambda values: values.to(x0.dtype).view(-1, *[1] * (x0.ndim - 1))  # noqa: E731
        return x0.clamp(-per_sample(s), per_sample(s)) * per_sample(bound / s)


def posterior_scale(alphas_cumprod: Tensor) -> Tensor:
    """sqrt(abar): the scale of E[x0 | x_t] = sqrt(abar) x_t for unit-variance Gaussian data, relative to
    the data's own (1 with no noise, 0 at pure noise)."""
    return alphas_cumprod.clamp(0, 1).sqrt()


def data_percentile(values: Tensor, percentile: float = 0.995) -> float:
    """The ``percentile`` of |values| over every entry: the ``bound`` for data like ``values``."""
    return float(torch.quantile(values.detach().flatten().abs().float(), percentile))
