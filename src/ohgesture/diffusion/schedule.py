"""Noise schedules: the betas of the forward process and the constants derived from them.

Step indices run from 0 to T-1; index ``i`` is the thesis' step ``t = i + 1`` (Eq. 1.1-1.2). All
constants are float64 so that 1000-step products stay accurate; they are cast to the sample's dtype
when used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Literal

import torch
from torch import Tensor

ScheduleKind = Literal["linear", "cosine"]


def linear_betas(T: int = 1000) -> Tensor:
    """DDPM's linear betas from 1e-4 to 0.02 (Ho et al. 2020), scaled by 1000 / T as improved DDPM does,
    so that a process of another length still ends near pure noise."""
    scale = 1000.0 / T
    return torch.linspace(scale * 1e-4, scale * 0.02, T, dtype=torch.float64)


def cosine_alpha_bar(t: Tensor, s: float = 0.008) -> Tensor:
    """The cosine schedule's closed form f(t) / f(0) with f(t) = cos^2((t + s) / (1 + s) * pi / 2), where
    ``t`` is the fraction of the process in [0, 1] (Nichol & Dhariwal 2021, Eq. 17)."""

    def f(u: Tensor) -> Tensor:
        return torch.cos((u + s) / (1 + s) * math.pi / 2) ** 2

    return f(t) / f(torch.zeros_like(t))


def cosine_betas(T: int = 1000, s: float = 0.008, max_beta: float = 0.999) -> Tensor:
    """Betas whose cumulative product follows ``cosine_alpha_bar``; clipped at ``max_beta`` because the
    closed form reaches 0 at t = 1, which would make the last beta 1 (Nichol & Dhariwal 2021)."""
    fractions = torch.arange(T + 1, dtype=torch.float64) / T
    alpha_bar = cosine_alpha_bar(fractions, s)
    return torch.clamp(1 - alpha_bar[1:] / alpha_bar[:-1], max=max_beta)


@dataclass(frozen=True, eq=False)
class Schedule:
    """A discrete forward process over ``num_steps`` steps and the posterior q(x_{t-1} | x_t, x_0).

    ``timesteps[i]`` is the timestep the model was trained on for step ``i``: equal to ``i`` for a
    training schedule, a subset after ``respace``. Models always receive ``timesteps``, never ``i``.
    """

    betas: Tensor  # (N,)
    timesteps: Tensor  # (N,) long
    alphas: Tensor  # (N,)
    alphas_cumprod: Tensor  # (N,) alpha_bar_t
    alphas_cumprod_prev: Tensor  # (N,) alpha_bar_{t-1}, with alpha_bar before the first step = 1
    posterior_variance: Tensor  # (N,) beta tilde: sigma_t^2 of the thesis' Algorithm 2, step 3
    posterior_mean_coef_x0: Tensor  # (N,) weight of x_0 in the posterior mean
    posterior_mean_coef_xt: Tensor  # (N,) weight of x_t in the posterior mean

    @classmethod
    def from_betas(cls, betas: Tensor, timesteps: Tensor | None = None) -> Schedule:
        return cls.from_alphas_cumprod(torch.cumprod(1 - betas.to(torch.float64), dim=0), timesteps)

    @classmethod
    def from_alphas_cumprod(cls, alphas_cumprod: Tensor, timesteps: Tensor | None = None) -> Schedule:
        """The schedule with these alpha_bar; kept exactly, since recovering them from betas near 1 would
        lose their tiny last values to rounding."""
        alphas_cumprod = alphas_cumprod.to(torch.float64)
        if timesteps is None:
            timesteps = torch.arange(len(alphas_cumprod))
        alphas_cumprod_prev = torch.cat([torch.ones(1, dtype=torch.float64), alphas_cumprod[:-1]])
        alphas = alphas_cumprod / alphas_cumprod_prev
        betas = 1 - alphas
        return cls(
            betas=betas,
            timesteps=timesteps.to(torch.long),
            alphas=alphas,
            alphas_cumprod=alphas_cumprod,
            alphas_cumprod_prev=alphas_cumprod_prev,
            posterior_variance=betas * (1 - alphas_cumprod_prev) / (1 - alphas_cumprod),
            posterior_mean_coef_x0=betas * alphas_cumprod_prev.sqrt() / (1 - alphas_cumprod),
            posterior_mean_coef_xt=(1 - alphas_cumprod_prev) * alphas.sqrt() / (1 - alphas_cumprod),
        )

    @property
    def num_steps(self) -> int:
        return len(self.betas)

    def to(self, device: torch.device | str) -> Schedule:
        """This schedule with its tensors on ``device``: moved once before sampling, so that no step
        copies constants from the host."""
        return Schedule(**{field.name: getattr(self, field.name).to(device) for field in fields(self)})


def make_schedule(kind: ScheduleKind = "cosine", T: int = 1000) -> Schedule:
    """The training schedule of ``T`` steps: "linear" (DDPM) or "cosine" (improved DDPM, OHGesture)."""
    makers = {"linear": linear_betas, "cosine": cosine_betas}
    if kind not in makers:
        raise ValueError(f"unknown noise schedule {kind!r}; expected one of {sorted(makers)}")
    return Schedule.from_betas(makers[kind](T))


Spacing = Literal["sqrt", "linear"]


def respace(schedule: Schedule, steps: int, spacing: Spacing = "linear") -> Schedule:
    """A schedule over ``steps`` of the steps of ``schedule``: the last always, the first too when
    ``steps`` > 1.

    As improved DDPM's respacing: the kept steps keep their alpha_bar, and the new betas are
    ``1 - alpha_bar[k_i] / alpha_bar[k_{i-1}]``, so q(x_t | x_0) is unchanged at every kept step and the
    samplers run in ``steps`` model calls. Respacing a respaced schedule maps through to the original
    timesteps. Which steps are kept (:func:`kept_steps`) is ``spacing``'s choice.
    """
    if not 1 <= steps <= schedule.num_steps:
        raise ValueError(f"cannot respace a {schedule.num_steps}-step schedule to {steps} steps")
    kept = kept_steps(schedule.num_steps, steps, spacing)
    return Schedule.from_alphas_cumprod(schedule.alphas_cumprod[kept], schedule.timesteps[kept])


def kept_steps(total: int, steps: int, spacing: Spacing) -> Tensor:
    """The indices (steps,) of the ``total`` steps that a ``steps``-step sampler visits, ascending.

    With u_k running evenly from 1 down to 0 (counted from the noisiest step, so that even a single step
    starts there), step k is ``(total - 1) * u_k`` for "linear" (DDIM's uniform spacing, Song et al.
    2021) and ``(total - 1) * sqrt(u_k)`` for "sqrt", which puts more of the steps at high noise, where
    the sample's coarse shape is decided, and fewer near the end, where an x0 estimate hardly moves
    (docs/PERFORMANCE.md measures it). Where rounding would keep a step twice (only "sqrt" above
    ``total / 2`` steps), the lower of the two moves down to the next free step, so the count stays
    ``steps``.
    """
    if spacing not in ("sqrt", "linear"):
        raise ValueError(f"unknown step spacing {spacing!r}; expected 'sqrt' or 'linear'")
    u = torch.linspace(1, 0, steps, dtype=torch.float64)
    kept = ((total - 1) * (u.sqrt() if spacing == "sqrt" else u)).round().long().flip(0)
    for i in range(steps - 2, -1, -1):  # from the noisiest down: each strictly below the one above
        kept[i] = min(kept[i], kept[i + 1] - 1)
    return kept
