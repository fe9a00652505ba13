"""Samplers: from noise to x0 with a trained denoiser. Pure functions with one signature.

``model_fn(x_t, t) -> output`` receives the ORIGINAL timesteps ``schedule.timesteps[i]`` (B,) long, and
returns what it was trained to predict (``prediction``: "x0", "eps" or "v"); the samplers convert
through ``process``, so x0 models (OHGesture) and eps models (EMoG) run unchanged. A respaced schedule
(``respace``) runs in fewer model calls, e.g. DDIM with 25 steps, or DPM-Solver++(2M), whose
second-order steps reach DDIM's quality in fewer of them.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

from ohgesture.diffusion.guidance import Known, KnownFn, ModelFn, impose_known, known_at, paste_known
from ohgesture.diffusion.noise import Generators, gaussian, generator_device
from ohgesture.diffusion.process import (
    Prediction,
    check_prediction,
    per_sample,
    posterior_mean,
    predict_x0,
    x0_to_eps,
)
from ohgesture.diffusion.schedule import Schedule

Callback = Callable[[int, int, Tensor, Tensor], None]
# (x_t, x0_hat, step, t) -> x_{t-1}
Step = Callable[[Tensor, Tensor, int, Tensor], Tensor]


def standard_normal(like: Tensor, generator: Generators) -> Tensor:
    return gaussian(like.shape, generator, like.device, like.dtype)


def initial_noise(
    shape: tuple[int, ...],
    noise: Tensor | None,
    generator: Generators,
    device: torch.device | str | None,
) -> Tensor:
    """x_T: the given ``noise``, or a fresh draw on ``device`` (default: the generator's device)."""
    if noise is not None:
        if tuple(noise.shape) != tuple(shape):
            raise ValueError(f"initial noise has shape {tuple(noise.shape)}, expected {tuple(shape)}")
        return noise
    return gaussian(shape, generator, device if device is not None else generator_device(generator))


@torch.no_grad()
def denoise_loop(
    model_fn: ModelFn,
    shape: tuple[int, ...],
    schedule: Schedule,
    step_fn: Step,
    *,
    prediction: Prediction,
    generator: Generators,
    noise: Tensor | None,
    callback: Callback | None,
    known: Known | KnownFn | None,
    clip_x0: float | None,
    device: torch.device | str | None,
) -> Tensor:
    """Run the reverse process from step N-1 down to 0, ``step_fn`` deciding each x_{t-1}. Without
    autograd, since a graph kept across hundreds of steps would exhaust memory; a model_fn that needs
    gradients can open ``torch.enable_grad()`` itself."""
    check_prediction(prediction)
    x_t = initial_noise(shape, noise, generator, device)  # (B, ...)
    schedule = schedule.to(x_t.device)
    num_steps = schedule.num_steps
    x0_hat = None
    for progress, step in enumerate(reversed(range(num_steps))):
        fixed = known_at(known, x0_hat)
        if fixed is not None:
            x_t = impose_known(x_t, fixed, schedule, step, generator)
        t = torch.full((shape[0],), step, dtype=torch.long, device=x_t.device)
        output = model_fn(x_t, schedule.timesteps[t])
        x0_hat = predict_x0(prediction, output, x_t, t, schedule)
        if clip_x0 is not None:
            x0_hat = x0_hat.clamp(-clip_x0, clip_x0)
        if callback is not None:
            callback(progress, num_steps, x_t, x0_hat)
        x_t = step_fn(x_t, x0_hat, step, t)
    fixed = known_at(known, x0_hat)
    return x_t if fixed is None else paste_known(x_t, fixed)


def ddpm_sample(
    model_fn: ModelFn,
    shape: tuple[int, ...],
    schedule: Schedule,
    *,
    prediction: Prediction,
    generator: Generators = None,
    noise: Tensor | None = None,
    callback: Callback | None = None,
    known: Known | KnownFn | None = None,
    clip_x0: float | None = None,
    device: torch.device | str | None = None,
) -> Tensor:
    """DDPM ancestral sampling: x_{t-1} = mu(x0_hat, x_t) + sigma_t z, no noise at the last step.

    mu is the posterior mean of q(x_{t-1} | x_t, x0_hat) and sigma_t^2 the posterior variance
    (1 - alpha_bar_{t-1}) / (1 - alpha_bar_t) * beta_t: the thesis' Algorithm 4 for x0 models, and
    Algorithm 2 (Eq. 1.6) for eps models, whose x0_hat comes from EMoG Eq. 7.

    ``known`` fixes parts of the sample (inpainting, see ``guidance.Known``; a ``KnownFn`` ties them
    to the previous step's estimate); ``clip_x0`` clamps x0_hat
    to [-clip_x0, clip_x0]; ``callback(step_index, num_steps, x_t, x0_hat)`` is called once per step,
    ``step_index`` counting 0, 1, ... up.
    """

    def step_fn(x_t: Tensor, x0_hat: Tensor, step: int, t: Tensor) -> Tensor:
        mean = posterior_mean(schedule, x0_hat, x_t, t)
        if step == 0:
            return mean
        return mean + per_sample(schedule.posterior_variance.sqrt(), t, x_t) * standard_normal(x_t, generator)

    return denoise_loop(
        model_fn,
        shape,
        schedule,
        step_fn,
        prediction=prediction,
        generator=generator,
        noise=noise,
        callback=callback,
        known=known,
        clip_x0=clip_x0,
        device=device,
    )


def ddim_sigma(schedule: Schedule, eta: float) -> Tensor:
    """DDIM's per-step noise: eta * sqrt((1 - a_prev) / (1 - a) * (1 - a / a_prev)), a = alpha_bar_t
    (Song et al. 2021, Eq. 16). eta 1 is DDPM's posterior standard deviation; eta 0 is deterministic."""
    a, a_prev = schedule.alphas_cumprod, schedule.alphas_cumprod_prev
    return eta * ((1 - a_prev) / (1 - a) * (1 - a / a_prev)).sqrt()  # (N,)


def ddim_sample(
    model_fn: ModelFn,
    shape: tuple[int, ...],
    schedule: Schedule,
    *,
    prediction: Prediction,
    eta: float = 0.0,
    generator: Generators = None,
    noise: Tensor | None = None,
    callback: Callback | None = None,
    known: Known | KnownFn | None = None,
    clip_x0: float | None = None,
    device: torch.device | str | None = None,
) -> Tensor:
    """DDIM (Song et al. 2021, Eq. 12): x_{t-1} = sqrt(a_prev) x0_hat + sqrt(1 - a_prev - sigma^2) eps_hat
    + sigma z, with sigma from ``ddim_sigma``. eta 0 maps the same initial noise to the same sample;
    eta 1 equals ``ddpm_sample``. Other arguments as ``ddpm_sample``.
    """
    sigmas = ddim_sigma(schedule, eta)

    def step_fn(x_t: Tensor, x0_hat: Tensor, step: int, t: Tensor) -> Tensor:
        # eps from the (possibly clipped) x0 estimate, so both stay consistent with x_t
        eps_hat = x0_to_eps(schedule, x_t, t, x0_hat)
        a_prev = per_sample(schedule.alphas_cumprod_prev, t, x_t)
        sigma = per_sample(sigmas, t, x_t)
        direction = (1 - a_prev - sigma**2).clamp(min=0).sqrt() * eps_hat
        x_prev = a_prev.sqrt() * x0_hat + direction
        if eta == 0 or step == 0:
            return x_prev
        return x_prev + sigma * standard_normal(x_t, generator)

    return denoise_loop(
        model_fn,
        shape,
        schedule,
        step_fn,
        prediction=prediction,
        generator=generator,
        noise=noise,
        callback=callback,
        known=known,
        clip_x0=clip_x0,
        device=device,
    )


LOWEST = 2

def half_log_snr(alphas_cumprod: Tensor) -> Tensor:
    """lambda = log(alpha / sigma) with alpha = sqrt(abar), sigma = sqrt(1 - abar): DPM-Solver's time
    variable, +inf where abar is 1 (clean data)."""
    return 0.5 * (alphas_cumprod.log() - (-alphas_cumprod).log1p())


def dpmpp_sample(
    model_fn: ModelFn,
    shape: tuple[int, ...],
    schedule: Schedule,
    *,
    prediction: Prediction,
    generator: Generators = None,
    noise: Tensor | None = None,
    callback: Callback | None = None,
    known: Known | KnownFn | None = None,
    clip_x0: float | None = None,
    device: torch.device | str | None = None,
) -> Tensor:
    """DPM-Solver++(2M) (Lu et al. 2022, "DPM-Solver++: Fast Solver for Guided Sampling of Diffusion
    Probabilistic Models", Algorithm 2): a second-order multistep solver of the probability-flow ODE in
    its data-prediction form, reusing the previous step's x0 estimate instead of a second model call.

    With lambda = log(alpha / sigma) and h_i = lambda_{i-1} - lambda_i for the step from t_i to t_{i-1}:
    ``x_{t-1} = (sigma_{t-1} / sigma_t) x_t + alpha_{t-1} (1 - e^{-h}) D``, where D is the current x0
    estimate on the first step (that step is exactly DDIM's, eta 0) and on the last one (whose target
    sigma is 0, so it returns the estimate itself), and otherwise
    ``D = (1 + 1 / (2 r)) x0_t - 1 / (2 r) x0_{t+1}`` with ``r = h_prev / h``.

    The step into the schedule's first step (t = 0) is first order too, as the paper's solver lowers
    the order at the final steps: a time-uniform respacing makes that step's h several times the one
    before (lambda climbs steeply near clean data), so r is small and the extrapolation would multiply
    the estimates' errors by 1 / (2 r). On Gaussian data with the exact denoiser this is what makes 10
    steps land as close to the exact ODE solution as DDIM's 25 (tests/test_diffusion.py).

    Deterministic, like DDIM with eta 0. Working on x0 estimates, it serves x0 and eps models alike
    (eps through EMoG Eq. 7), takes guidance in ``model_fn`` and ``clip_x0`` thresholding as the paper
    intends, and inpainting as the other samplers do. Other arguments as ``ddpm_sample``.
    """
    lam = half_log_snr(schedule.alphas_cumprod)  # (N,)
    lam_prev = half_log_snr(schedule.alphas_cumprod_prev)  # (N,) +inf at the last step
    sigma_ratio = ((1 - schedule.alphas_cumprod_prev) / (1 - schedule.alphas_cumprod)).sqrt()  # (N,)
    data_gain = schedule.alphas_cumprod_prev.sqrt() * -torch.expm1(lam - lam_prev)  # (N,) alpha (1 - e^-h)
    # r_i = h_{i+1} / h_i, read on the host once rather than at every step
    step_ratios = ((lam[:-1] - lam[1:]) / (lam_prev[:-1] - lam[:-1])).tolist()  # (N - 1,)
    previous_x0: Tensor | None = None  # the x0 estimate of the step before

    def step_fn(x_t: Tensor, x0_hat: Tensor, step: int, t: Tensor) -> Tensor:
        nonlocal previous_x0
        if step == 0:
            return x0_hat
        data = x0_hat
        if previous_x0 is not None and step > 1:
            r = step_ratios[step]
            data = (1 + 1 / (2 * r)) * x0_hat - 1 / (2 * r) * previous_x0
        previous_x0 = x0_hat
        return per_sample(sigma_ratio, t, x_t) * x_t + per_sample(data_gain, t, x_t) * data

    return denoise_loop(
        model_fn,
        shape,
        schedule,
        step_fn,
        prediction=prediction,
        generator=generator,
        noise=noise,
        callback=callback,
        known=known,
        clip_x0=clip_x0,
        device=device,
    )


SAMPLERS = ("ddpm", "ddim", "dpmpp")


def sample(
    name: str,
    model_fn: ModelFn,
    shape: tuple[int, ...],
    schedule: Schedule,
    *,
    prediction: Prediction,
    eta: float = 0.0,
    generator: Generators = None,
    noise: Tensor | None = None,
    callback: Callback | None = None,
    known: Known | KnownFn | None = None,
    clip_x0: float | None = None,
    device: torch.device | str | None = None,
) -> Tensor:
    """Run the sampler called ``name`` ("ddpm", "ddim" or "dpmpp"); ``eta`` is DDIM's, the others
    ignore it."""
    options = {
        "prediction": prediction,
        "generator": generator,
        "noise": noise,
        "callback": callback,
        "known": known,
        "clip_x0": clip_x0,
        "device": device,
    }
    if name == "ddpm":
        return ddpm_sample(model_fn, shape, schedule, **options)
    if name == "ddim":
        return ddim_sample(model_fn, shape, schedule, eta=eta, **options)
    if name == "dpmpp":
        return dpmpp_sample(model_fn, shape, schedule, **options)
    raise ValueError(f"unknown sampler {name!r}; expected one of {list(SAMPLERS)}")
