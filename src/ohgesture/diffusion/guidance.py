"""Steering a sampler: classifier-free guidance, interpolation between two conditions, and inpainting of
known parts of the sample.

A model function is ``model_fn(x_t, t) -> output`` with ``t`` the original timesteps (B,); guidance
wraps model functions into new ones, so the samplers need not know it is there.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from ohgesture.diffusion.noise import Generators, gaussian
from ohgesture.diffusion.process import q_sample
from ohgesture.diffusion.schedule import Schedule

ModelFn = Callable[[Tensor, Tensor], Tensor]
Denoiser = Callable[[Tensor, Tensor, Any], Tensor]


def combine(output_a: Tensor, output_b: Tensor, gamma: float) -> Tensor:
    """gamma * a + (1 - gamma) * b: exactly a at gamma 1 and exactly b at gamma 0."""
    return gamma * output_a + (1 - gamma) * output_b


def cfg(model_fn_cond: ModelFn, model_fn_uncond: ModelFn, gamma: float) -> ModelFn:
    """Classifier-free guidance: gamma * G(x_t, t, c) + (1 - gamma) * G(x_t, t, c_null) (thesis Eq. 1.7,
    1.9). gamma 1 is the conditional model; gamma > 1 pushes further towards the condition.

    The combination applies to whatever the model outputs. For an eps model, combining the eps equals
    combining the x0 estimates, since at fixed (x_t, t) the map eps -> x0 is affine and the weights sum to 1.
    """

    def guided(x_t: Tensor, t: Tensor) -> Tensor:
        return combine(model_fn_cond(x_t, t), model_fn_uncond(x_t, t), gamma)

    return guided


def interpolate(model_fn_c1: ModelFn, model_fn_c2: ModelFn, gamma: float) -> ModelFn:
    """Interpolation between two conditions, gamma * G(x_t, t, c1) + (1 - gamma) * G(x_t, t, c2): the
    thesis' emotion interpolation with c1 = [s, e1, a, v] and c2 = [s, e2, a, v] (after Eq. 1.9).
    As ``cfg``, it combines the model's raw outputs (eps or x0 alike)."""
    return cfg(model_fn_c1, model_fn_c2, gamma)


def cfg_batched(denoise: Denoiser, condition_pair: Any, gamma: float) -> ModelFn:
    """``cfg`` (or ``interpolate``) in ONE forward pass of batch 2B instead of two of batch B.

    ``denoise(x, t, condition)`` is the denoiser; ``condition_pair`` is a condition for a batch of 2B
    whose first B rows are c (or c1) and last B rows c_null (or c2), built once by the caller, who knows
    how its conditions concatenate.
    """

    def guided(x_t: Tensor, t: Tensor) -> Tensor:
        both = denoise(torch.cat([x_t, x_t]), torch.cat([t, t]), condition_pair)  # (2B, ...)
        output_a, output_b = both.chunk(2)
        return combine(output_a, output_b, gamma)

    return guided


@dataclass(frozen=True, eq=False)
class Known:
    """Parts of the sample fixed to reference values (inpainting).

    ``values`` and ``mask`` broadcast to the sample's shape (B, ...); mask 1 (or True) marks known
    entries. EMoG's seed pose: the first frames known; its body-part editing: the chosen joints unknown
    and the rest known.
    """

    values: Tensor
    mask: Tensor


KnownFn = Callable[[Tensor | None], Known | None]
"""Known parts that follow the sampler's own estimate: called at the start of every step with the
previous step's x0 estimate (None at the first step), and once more after the last step with its
estimate for the final paste. Parts of one sample tied to other parts' current estimates (the
overlapping clips of a sequence denoised side by side) are inpainted this way, the tie tightening as
the estimates converge; a Known is this with values that never change."""


def known_at(known: Known | KnownFn | None, previous_x0: Tensor | None) -> Known | None:
    """The Known of a step: ``known`` itself, or what the KnownFn gives for the previous estimate."""
    return known(previous_x0) if callable(known) else known


def paste_known(x: Tensor, known: Known) -> Tensor:
    """``x`` with its known entries set exactly to ``known.values``."""
    mask = known.mask.to(x.device).bool()
    return torch.where(mask, known.values.to(x), x)


def impose_known(
    x_t: Tensor, known: Known, schedule: Schedule, step: int, generator: Generators = None
) -> Tensor:
    """``x_t`` with its known entries replaced by the reference noised to ``step``, with fresh noise
    (EMoG Eq. 1 applied to the seed pose or to the kept joints at every step).

    Replacement only approximates the conditional distribution of the unknown part: the model sees a
    known part drawn independently of the unknown one, so the two agree only through the model's
    prediction, step after step.
    """
    values = known.values.to(x_t).expand_as(x_t)  # (B, ...)
    noise = gaussian(x_t.shape, generator, x_t.device, x_t.dtype)
    t = torch.full((x_t.shape[0],), step, dtype=torch.long, device=x_t.device)
    return paste_known(x_t, Known(q_sample(schedule, values, t, noise), known.mask))
