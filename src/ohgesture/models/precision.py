"""A bfloat16 copy of a denoiser for sampling: the weights of its trunk cast to bfloat16 once.

Under bfloat16 autocast a CPU recasts every float32 weight at every call, and the small operations
between the products (norms, modulations, attention reshapes) pass between the two types: for EMoG the
casts took half the time, and autocast ran 1.7x slower than float32. Held in bfloat16, the weights are
cast once, and the products run on the CPU's bfloat16 units (AMX) without a cast in between.

A model names the submodules that make its trunk (``bfloat16_trunk``); the rest (the embeddings, the
output head) stays float32, and the model's ``forward`` casts its inputs to the trunk's type where they
enter it. The float32 model is what is trained and saved: the copy shares nothing with it.
"""

from __future__ import annotations

import copy

import torch
from torch import nn


def bfloat16_copy(model: nn.Module) -> nn.Module:
    """A copy of ``model`` in eval mode, without gradients, whose ``model.bfloat16_trunk`` submodules
    hold bfloat16 weights. The model must name a trunk (a non-empty ``bfloat16_trunk``)."""
    names = getattr(model, "bfloat16_trunk", ())
    if not names:
        raise ValueError(f"{type(model).__name__} names no bfloat16_trunk to hold in bfloat16")
    half = copy.deepcopy(model).eval().requires_grad_(False)
    for name in names:
        getattr(half, name).to(torch.bfloat16)
    return half
