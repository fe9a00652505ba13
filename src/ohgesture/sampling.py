"""Sampling one clip from a trained denoiser: the generation core that long-form synthesis builds on.

``sample_clip`` turns a Conditioning into normalised motion features (B, N, J, C). It respaces the
training schedule to the requested number of steps, wraps the model into the diffusion core's
``model_fn(x_t, t)``, and steers it with a weighted sum of the model's outputs under a few conditions:

- plain: ``G(c)``;
- emotion interpolation (thesis 1.2.2): ``mix G(c_e1) + (1 - mix) G(c_e2)``;
- classifier-free guidance (thesis Eq. 1.9): ``gamma G(c) + (1 - gamma) G(c_null)``;
- both: guidance applied to the interpolated model,
  ``gamma [mix G(c_e1) + (1 - mix) G(c_e2)] + (1 - gamma) G(c_null)``. ``c_null`` drops the emotion,
  so both emotions share it: three terms whose weights sum to 1.

All terms come from ONE forward pass over the conditions stacked along the batch, and a term of weight
0 is left out, so ``guidance=1`` (and ``mix=1``) runs exactly the plain conditional model.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import reduce

import torch
from torch import Tensor, nn

from ohgesture.conditioning import Conditioning
from ohgesture.diffusion import (
    Callback,
    Known,
    KnownFn,
    ModelFn,
    Schedule,
    predict_x0,
    respace,
    sample,
    x0_to_eps,
)
from ohgesture.diffusion.noise import Generators
from ohgesture.diffusion.threshold import DynamicThreshold
from ohgesture.generation_options import DEFAULT_SAMPLER, DEFAULT_SPACING, DEFAULT_STEPS, spacing_for

Term = tuple[Conditioning, float]


def model_shape(model: nn.Module, batch: int, frames: int) -> tuple[int, int, int, int]:
    """The shape (B, N, J, C) of ``batch`` clips of ``frames`` frames in the model's features."""
    return batch, frames, model.num_joints, model.channels


def model_device(model: nn.Module) -> torch.device:
    return next(model.parameters()).device


def guidance_terms(cond: Conditioning, guidance: float = 1.0, emotion_to: Tensor | None = None,
                   mix: float | None = None) -> list[Term]:
    """The (condition, weight) pairs whose weighted model outputs steer the sampler; weights sum to 1
    and zero weights are left out. ``cond.emotion`` is e1 and ``emotion_to`` e2."""
    if (emotion_to is None) != (mix is None):
        raise ValueError("emotion interpolation needs both emotion_to and mix (or neither)")
    terms = [(cond, 1.0)]
    if emotion_to is not None:
        other = torch.as_tensor(emotion_to, device=cond.emotion.device).expand(cond.batch_size)
        terms = [(cond, mix), (cond.with_emotion(other), 1.0 - mix)]
    if guidance != 1.0:
        terms = [(c, guidance * weight) for c, weight in terms] + [(cond.null(), 1.0 - guidance)]
    return [(c, weight) for c, weight in terms if weight != 0.0]


def weighted_model_fn(model: nn.Module, terms: Sequence[Term]) -> ModelFn:
    """``model_fn(x_t, t) = sum_k w_k G(x_t, t, c_k)`` in one forward pass of batch K*B (a plain
    forward when K is 1): ``cfg_batched`` of the diffusion core, for any number of conditions."""
    conditions, weights = zip(*terms, strict=True)
    if len(terms) == 1:
        return lambda x_t, t: model(x_t, t, conditions[0])
    stacked = reduce(Conditioning.concat, conditions)
    count = len(terms)

    def guided(x_t: Tensor, t: Tensor) -> Tensor:
        outputs = model(torch.cat([x_t] * count), torch.cat([t] * count), stacked)  # (K*B, ...)
        return sum(weight * output for weight, output in zip(weights, outputs.chunk(count), strict=True))

    return guided


def thresholded(model_fn: ModelFn, prediction: str, schedule: Schedule,
                threshold: DynamicThreshold) -> tuple[ModelFn, str]:
    """``model_fn`` whose x0 estimate is dynamically thresholded, and the prediction type it now has:
    x0 for an x0 model, eps for the others (the thresholded x0 turned back into the noise it implies).
    ``schedule`` is the training schedule, which the model's timesteps index; the threshold gets each
    step's alpha_bar, to bound the estimate at the posterior mean's scale there."""

    def model_x0(x_t: Tensor, t: Tensor) -> Tensor:
        x0_hat = predict_x0(prediction, model_fn(x_t, t), x_t, t, schedule)
        return threshold(x0_hat, schedule.alphas_cumprod[t])

    if prediction == "x0":
        return model_x0, "x0"
    return (lambda x_t, t: x0_to_eps(schedule, x_t, t, model_x0(x_t, t))), "eps"


def sample_clip(
    model: nn.Module,
    cond: Conditioning,
    num_frames: int,
    schedule: Schedule,
    *,
    sampler: str = DEFAULT_SAMPLER,
    steps: int = DEFAULT_STEPS,
    spacing: str = DEFAULT_SPACING,
    eta: float = 0.0,
    guidance: float = 1.0,
    emotion_to: Tensor | None = None,
    mix: float | None = None,
    known: Known | None = None,
    generator: Generators = None,
    callback: Callback | None = None,
    threshold: DynamicThreshold | None = None,
    bf16: bool = False,
) -> Tensor:
    """Sample B clips of ``num_frames`` frames under ``cond``: normalised features (B, N, J, C).

    ``schedule`` is the training schedule; it is respaced to ``steps`` with ``spacing`` ("sqrt",
    "linear" (``diffusion.schedule.kept_steps``), or "auto": sqrt for x0 models, linear for the others,
    ``generation_options.spacing_for``); ``steps`` equal to its length runs the full chain, e.g. DDPM
    with 1000. ``sampler`` is "ddim" (with ``eta``), "dpmpp"
    (DPM-Solver++(2M), deterministic) or "ddpm";
    ``guidance`` is gamma of Eq. 1.9; ``emotion_to`` (B,) or a scalar id with ``mix`` interpolates from
    ``cond.emotion`` towards it (composition in the module docstring); ``known`` fixes frames or joints
    by inpainting; ``callback(step_index, num_steps, x_t, x0_hat)`` reports progress; ``threshold``
    dynamically thresholds the x0 estimate of every step (for eps models, see ``diffusion.threshold``);
    ``bf16`` runs the model under bfloat16 autocast (its output heads stay float32, as does the sampler).
    The model runs in eval mode under ``torch.inference_mode`` (its mode is restored afterwards), with
    the schedules moved to its device once. ``generator`` (one, or one per clip) lives on the model's
    device; the same generator state gives the same clips, bit for bit.
    """
    if cond.audio.shape[1] != num_frames:
        raise ValueError(f"the condition covers {cond.audio.shape[1]} frames, not num_frames {num_frames}")
    model_fn = weighted_model_fn(model, guidance_terms(cond, guidance, emotion_to, mix))
    return _run(model, model_fn, known, (cond.batch_size, num_frames), schedule, sampler=sampler,
                steps=steps, spacing=spacing, eta=eta, generator=generator, callback=callback,
                threshold=threshold, bf16=bf16)


Tie = Callable[[Tensor | None], tuple[Conditioning, Known | None]]
"""A batch's condition and known parts for one step, from the previous step's x0 estimate (B, N, J, C)
(None at the first step)."""


def sample_tied(
    model: nn.Module,
    tie: Tie,
    num_frames: int,
    schedule: Schedule,
    *,
    sampler: str = DEFAULT_SAMPLER,
    steps: int = DEFAULT_STEPS,
    spacing: str = DEFAULT_SPACING,
    eta: float = 0.0,
    guidance: float = 1.0,
    emotion_to: Tensor | None = None,
    mix: float | None = None,
    generator: Generators = None,
    callback: Callback | None = None,
    threshold: DynamicThreshold | None = None,
    bf16: bool = False,
) -> Tensor:
    """:func:`sample_clip` for clips denoised side by side whose conditions and known parts are taken
    from each other's current estimates (a sequence's clips, each seeded by or inpainted to the one
    before): every step asks ``tie`` for them, given the previous step's x0 estimate of the batch, so
    the clips agree ever more closely as their estimates converge (a Jacobi iteration on the chain
    that sampling the clips one after another solves exactly). Other arguments as :func:`sample_clip`.
    """
    first, _ = tie(None)
    if first.audio.shape[1] != num_frames:
        raise ValueError(f"the condition covers {first.audio.shape[1]} frames, not num_frames {num_frames}")
    current: list[ModelFn] = []

    def known(previous_x0: Tensor | None) -> Known | None:  # the core calls it first in every step
        cond, fixed = tie(previous_x0)
        current[:] = [weighted_model_fn(model, guidance_terms(cond, guidance, emotion_to, mix))]
        return fixed

    return _run(model, lambda x_t, t: current[0](x_t, t), known, (first.batch_size, num_frames), schedule,
                sampler=sampler, steps=steps, spacing=spacing, eta=eta, generator=generator,
                callback=callback, threshold=threshold, bf16=bf16)


def _run(model: nn.Module, model_fn: ModelFn, known: Known | KnownFn | None, size: tuple[int, int],
         schedule: Schedule, *, sampler: str, steps: int, spacing: str, eta: float, generator: Generators,
         callback: Callback | None, threshold: DynamicThreshold | None, bf16: bool) -> Tensor:
    """Run the sampler on ``model_fn`` for ``size`` = (B, N) clips, the model in eval and inference mode
    (and bfloat16 autocast if ``bf16``)."""
    device = model_device(model)
    prediction = model.prediction  # the network's own: "auto" spacing follows it, not the threshold's
    spaced = respace(schedule, steps, spacing_for(spacing, prediction)).to(device)
    if threshold is not None:
        model_fn, prediction = thresholded(model_fn, prediction, schedule.to(device), threshold)
    was_training = model.training
    model.eval()
    try:
        with torch.inference_mode(), torch.autocast(device.type, torch.bfloat16, enabled=bf16):
            return sample(sampler, model_fn, model_shape(model, *size), spaced, prediction=prediction,
                          eta=eta, generator=generator, callback=callback, known=known, device=device)
    finally:
        model.train(was_training)
