"""Gaussian noise for the samplers, from one generator or from one generator per sample.

With one generator per batch row, row ``b`` is drawn from generator ``b`` alone, so a sample is the
same whether it is denoised alone or beside others (the pipeline batches the clips of several takes).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

Generators = torch.Generator | Sequence[torch.Generator] | None


def generator_device(generator: Generators) -> torch.device | str:
    """Where ``generator`` (or the first of several) draws; the CPU without one."""
    if generator is None:
        return "cpu"
    first = generator if isinstance(generator, torch.Generator) else generator[0]
    return first.device


def gaussian(shape: Sequence[int], generator: Generators, device, dtype: torch.dtype = torch.float32
             ) -> Tensor:
    """Standard normal noise of ``shape`` (B, ...); a sequence of B generators draws row by row."""
    if generator is None or isinstance(generator, torch.Generator):
        return torch.randn(tuple(shape), generator=generator, device=device, dtype=dtype)
    if len(generator) != shape[0]:
        raise ValueError(f"{len(generator)} generators for a batch of {shape[0]}")
    rows = [torch.randn(tuple(shape[1:]), generator=g, device=device, dtype=dtype) for g in generator]
    return torch.stack(rows)
