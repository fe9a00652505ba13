"""Dynamic thresholding of the x0 estimate at sampling (Saharia et al. 2022, Imagen, Sec. 2.3).

An eps (or v) model's x0 estimate ``(x_t - sqrt(1 - abar) eps_hat) / sqrt(abar)`` carries the network's
error times sqrt((1 - abar) / abar), about 157 at the noisiest step of the linear schedule: a small
model's estimates there are many times larger than any data, and deterministic samplers (DDIM) carry
them into diverging samples. Imagen's remedy, for data in [-1, 1]: per sample, s = the p-th percentile
of |x0_hat|, s = max(s, 1), x0_hat clipped to [-s, s] and divided by s. For standardised data with no
hard range, ``bound`` takes the place of 1: the same percentile of the training data's |x0|, so an
estimate that looks like the data is left (almost) alone and an exploded one is scaled back to it.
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

    def __call__(self, x0: Tensor) -> Tensor:
        """x0 (B, ...) -> clip(x0, -s, s) * bound / s with s = max(bound, quantile_p |x0|) per sample."""
        level = torch.quantile(x0.detach().flatten(1).abs().float(), self.percentile, dim=1)  # (B,)
        s = level.clamp(min=self.bound).to(x0.dtype).view(-1, *[1] * (x0.ndim - 1))
        return x0.clamp(-s, s) * (self.bound / s)


def data_percentile(values: Tensor, percentile: float = 0.995) -> float:
    """The ``percentile`` of |values| over every entry: the ``bound`` for data like ``values``."""
    return float(torch.quantile(values.detach().flatten().abs().float(), percentile))
