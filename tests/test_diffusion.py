"""The diffusion core against closed forms: schedules, the forward process, and samplers driven by the
analytically optimal denoiser of Gaussian data, for which the right answer is known in advance."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import pytest
import torch
from torch import Tensor

from ohgesture.diffusion import (
    PREDICTIONS,
    Known,
    Schedule,
    cfg,
    cfg_batched,
    cosine_betas,
    ddim_sample,
    ddpm_sample,
    dpmpp_sample,
    eps_to_x0,
    interpolate,
    kept_steps,
    linear_betas,
    make_schedule,
    posterior_mean,
    predict_eps,
    predict_x0,
    q_sample,
    respace,
    sample,
    sample_timesteps,
    training_target,
    v_target,
    v_to_eps,
    v_to_x0,
    x0_to_eps,
)
from ohgesture.diffusion.noise import gaussian


@pytest.fixture(autouse=True, scope="module")
def one_thread() -> Iterator[None]:
    """These tensors are small: one thread is many times faster than several fighting over them."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


MEAN = torch.tensor([1.5, -0.5, 0.0, 2.0])
STD = torch.tensor([0.5, 1.0, 0.8, 1.5])


def gaussian_denoiser(base: Schedule, prediction: str, mean: Tensor, cov: Tensor) -> Callable:
    """The optimal denoiser of x0 ~ N(mean, cov) under x_t = a x0 + b eps, indexed by ORIGINAL timesteps:
    E[x0 | x_t] = mean + a cov (a^2 cov + b^2 I)^-1 (x_t - a mean), returned as x0 or eps."""

    def model_fn(x_t: Tensor, t: Tensor) -> Tensor:  # x_t (B, D), t (B,)
        alpha_bar = base.alphas_cumprod[t].to(x_t.dtype)[:, None, None]  # (B, 1, 1)
        a, b = alpha_bar.sqrt(), (1 - alpha_bar).sqrt()
        gain = a * cov @ torch.linalg.inv(a**2 * cov + b**2 * torch.eye(len(mean)))  # (B, D, D)
        x0 = mean + (gain @ (x_t - a[:, 0] * mean)[:, :, None])[:, :, 0]
        return x0 if prediction == "x0" else (x_t - a[:, 0] * x0) / b[:, 0]

    return model_fn


def independent_denoiser(base: Schedule, prediction: str) -> Callable:
    """The optimal denoiser of independent x0_d ~ N(MEAN_d, STD_d^2) over the last axis, any leading shape."""

    def model_fn(x_t: Tensor, t: Tensor) -> Tensor:
        alpha_bar = base.alphas_cumprod[t].to(x_t.dtype).reshape(-1, *([1] * (x_t.ndim - 1)))
        a, b = alpha_bar.sqrt(), (1 - alpha_bar).sqrt()
        x0 = MEAN + a * STD**2 * (x_t - a * MEAN) / (a**2 * STD**2 + b**2)
        return x0 if prediction == "x0" else (x_t - a * x0) / b

    return model_fn


def seeded(seed: int = 0) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


# schedules


def test_linear_betas_span_ddpm_range_scaled_by_length() -> None:
    assert linear_betas(1000)[[0, -1]].tolist() == pytest.approx([1e-4, 0.02])
    assert linear_betas(500)[[0, -1]].tolist() == pytest.approx([2e-4, 0.04])


def test_cosine_alphas_cumprod_follow_closed_form() -> None:
    s, T = 0.008, 1000
    schedule = Schedule.from_betas(cosine_betas(T, s))
    unclipped = cosine_betas(T, s) < 0.999
    f0 = math.cos(s / (1 + s) * math.pi / 2) ** 2
    closed = [math.cos(((i + 1) / T + s) / (1 + s) * math.pi / 2) ** 2 / f0 for i in range(T)]
    steps = torch.nonzero(unclipped)[:, 0]
    assert len(steps) > 990
    expected = torch.tensor(closed, dtype=torch.float64)[steps]
    torch.testing.assert_close(schedule.alphas_cumprod[steps], expected, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("kind", ["linear", "cosine"])
def test_schedule_is_monotone_and_starts_clean(kind: str) -> None:
    schedule = make_schedule(kind, 1000)
    alpha_bar = schedule.alphas_cumprod
    assert (alpha_bar[1:] < alpha_bar[:-1]).all()
    assert 0 < alpha_bar[-1] < 1e-3 and alpha_bar[0] > 0.999
    assert schedule.posterior_variance[0] == 0
    assert schedule.timesteps.tolist() == list(range(1000))


def test_posterior_matches_gaussian_conditioning() -> None:
    """q(x_{t-1} | x_t, x0) from the joint Gaussian of (x_{t-1}, x_t) given x0, derived afresh:
    x_{t-1} = a' x0 + b' e1, x_t = sqrt(alpha_t) x_{t-1} + sqrt(beta_t) e2."""
    schedule = make_schedule("cosine", 1000)
    t = torch.arange(1, 1000)
    a_prev, alpha = schedule.alphas_cumprod_prev[t], schedule.alphas[t]
    var_prev = 1 - a_prev
    cov = alpha.sqrt() * var_prev  # Cov(x_{t-1}, x_t | x0)
    var_t = 1 - schedule.alphas_cumprod[t]
    gain = cov / var_t
    torch.testing.assert_close(schedule.posterior_mean_coef_xt[t], gain)
    torch.testing.assert_close(
        schedule.posterior_mean_coef_x0[t], a_prev.sqrt() - gain * alpha.sqrt() * a_prev.sqrt()
    )
    torch.testing.assert_close(schedule.posterior_variance[t], var_prev - cov**2 / var_t)


def test_posterior_mean_from_eps_is_algorithm_2_mean() -> None:
    schedule = make_schedule("linear", 1000)
    t = torch.tensor([1, 10, 500, 999])
    x_t, eps = torch.randn(4, 3, generator=seeded(1)), torch.randn(4, 3, generator=seeded(2))
    beta, alpha, alpha_bar = (
        v[t][:, None].float() for v in (schedule.betas, schedule.alphas, schedule.alphas_cumprod)
    )
    eq_1_6 = (x_t - beta / (1 - alpha_bar).sqrt() * eps) / alpha.sqrt()
    mean = posterior_mean(schedule, eps_to_x0(schedule, x_t, t, eps), x_t, t)
    torch.testing.assert_close(mean, eq_1_6, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("spacing", ["linear", "sqrt"])
@pytest.mark.parametrize("steps", [1, 2, 25, 50, 600, 999, 1000])
def test_respacing_keeps_alphas_cumprod_at_kept_timesteps(steps: int, spacing: str) -> None:
    base = make_schedule("cosine", 1000)
    spaced = respace(base, steps, spacing)
    kept = spaced.timesteps
    assert spaced.num_steps == steps and len(kept) == steps
    assert kept[-1] == 999 and (steps == 1 or kept[0] == 0)
    assert (kept[1:] > kept[:-1]).all()
    torch.testing.assert_close(spaced.alphas_cumprod, base.alphas_cumprod[kept], rtol=1e-10, atol=0)


def test_kept_steps_are_worked_out_by_hand() -> None:
    """u runs 1, 0.5, 0: linear keeps 999 * u (499.5 rounds to even), sqrt 999 * sqrt(u) (706.4)."""
    assert kept_steps(1000, 3, "linear").tolist() == [0, 500, 999]
    assert kept_steps(1000, 3, "sqrt").tolist() == [0, 706, 999]
    assert kept_steps(1000, 25, "sqrt")[1] == round(999 * (1 / 24) ** 0.5)  # 204: one step below 20 %
    # u_k = k / 24: sqrt keeps k = 7..24 above t = 500 (sqrt(7 / 24) > 0.5005), linear k = 13..24
    assert int((kept_steps(1000, 25, "sqrt") > 500).sum()) == 18
    assert int((kept_steps(1000, 25, "linear") > 500).sum()) == 12


def test_sqrt_spacing_with_more_steps_than_distinct_roots_keeps_the_count() -> None:
    """Above 500 of 1000 steps, sqrt's noisiest steps round together; they move down to free steps."""
    kept = kept_steps(1000, 900, "sqrt")
    assert len(set(kept.tolist())) == 900 and kept[0] == 0 and kept[-1] == 999
    assert kept_steps(1000, 1000, "sqrt").tolist() == list(range(1000))


def test_respacing_twice_maps_to_original_timesteps() -> None:
    base = make_schedule("linear", 1000)
    twice = respace(respace(base, 100), 10)
    assert set(twice.timesteps.tolist()) <= set(respace(base, 100).timesteps.tolist())
    torch.testing.assert_close(twice.alphas_cumprod, base.alphas_cumprod[twice.timesteps], rtol=1e-10, atol=0)


def test_bad_schedule_arguments_are_refused() -> None:
    with pytest.raises(ValueError, match="unknown noise schedule 'quadratic'"):
        make_schedule("quadratic")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="cannot respace a 1000-step schedule to 2000"):
        respace(make_schedule(), 2000)
    with pytest.raises(ValueError, match="unknown step spacing 'quadratic'"):
        respace(make_schedule(), 10, "quadratic")  # type: ignore[arg-type]


# forward process and conversions


def test_q_sample_has_the_forward_marginal() -> None:
    schedule = make_schedule("cosine", 1000)
    n, step = 200_000, 300
    x0 = torch.full((n, 1), 2.0)
    t = torch.full((n,), step)
    x_t = q_sample(schedule, x0, t, torch.randn(n, 1, generator=seeded()))
    a = math.sqrt(schedule.alphas_cumprod[step])
    assert x_t.mean().item() == pytest.approx(2.0 * a, abs=0.01)
    assert x_t.std().item() == pytest.approx(math.sqrt(1 - a**2), rel=0.01)


def test_conversions_round_trip() -> None:
    schedule = make_schedule("cosine", 1000)
    t = torch.tensor([0, 1, 250, 700, 999])
    x0 = torch.randn(5, 3, 2, generator=seeded(1), dtype=torch.float64)  # (B, T, C)
    noise = torch.randn(5, 3, 2, generator=seeded(2), dtype=torch.float64)
    x_t = q_sample(schedule, x0, t, noise)
    v = v_target(schedule, x0, t, noise)
    torch.testing.assert_close(x0_to_eps(schedule, x_t, t, x0), noise)
    torch.testing.assert_close(eps_to_x0(schedule, x_t, t, noise), x0)
    torch.testing.assert_close(v_to_x0(schedule, x_t, t, v), x0)
    torch.testing.assert_close(v_to_eps(schedule, x_t, t, v), noise)
    for prediction in PREDICTIONS:
        target = training_target(prediction, x0, noise, t, schedule)
        torch.testing.assert_close(predict_x0(prediction, target, x_t, t, schedule), x0)
        torch.testing.assert_close(predict_eps(prediction, target, x_t, t, schedule), noise)


def test_unknown_prediction_is_refused() -> None:
    schedule = make_schedule("linear", 10)
    x = torch.zeros(2, 3)
    with pytest.raises(ValueError, match="unknown prediction type 'score'"):
        predict_x0("score", x, x, torch.zeros(2, dtype=torch.long), schedule)  # type: ignore[arg-type]


def test_sample_timesteps_uniform_and_seeded() -> None:
    t = sample_timesteps(100_000, 10, seeded(3))
    assert t.dtype == torch.long and t.min() == 0 and t.max() == 9
    counts = torch.bincount(t, minlength=10).double()
    assert ((counts / 10_000 - 1).abs() < 0.05).all()
    assert torch.equal(t, sample_timesteps(100_000, 10, seeded(3)))


# samplers


@pytest.mark.parametrize(
    ("sampler", "eta", "prediction"),
    [("ddpm", 0.0, "x0"), ("ddpm", 0.0, "eps"), ("ddim", 0.0, "x0"), ("ddim", 0.0, "eps")],
)
def test_full_chain_recovers_gaussian_data(sampler: str, eta: float, prediction: str) -> None:
    base = make_schedule("cosine", 1000)
    x = sample(
        sampler,
        independent_denoiser(base, prediction),
        (20_000, 4),
        base,
        prediction=prediction,
        eta=eta,
        generator=seeded(),
    )
    assert ((x.mean(0) - MEAN).abs() / STD < 0.05).all()
    assert ((x.std(0) / STD - 1).abs() < 0.03).all()


@pytest.mark.parametrize("kind", ["linear", "cosine"])
@pytest.mark.parametrize("prediction", ["x0", "eps", "v"])
@pytest.mark.parametrize(("sampler", "eta"), [("ddpm", 0.0), ("ddim", 0.0), ("ddim", 1.0)])
@pytest.mark.parametrize(("steps", "std_tolerance"), [(50, 0.15), (25, 0.25)])
def test_respaced_chain_recovers_gaussian_data(
    kind: str, prediction: str, sampler: str, eta: float, steps: int, std_tolerance: float
) -> None:
    """Few steps shrink the variance (each coarse step contracts; DDPM's posterior variance is the small
    one), so the spread is checked more loosely than the full chain's."""
    base = make_schedule(kind, 1000)
    x0_fn = independent_denoiser(base, "x0")

    def model_fn(x_t: Tensor, t: Tensor) -> Tensor:
        if prediction == "v":
            return v_target(base, x0_fn(x_t, t), t, x0_to_eps(base, x_t, t, x0_fn(x_t, t)))
        return independent_denoiser(base, prediction)(x_t, t)

    x = sample(
        sampler,
        model_fn,
        (20_000, 4),
        respace(base, steps),
        prediction=prediction,
        eta=eta,
        generator=seeded(),
    )
    assert ((x.mean(0) - MEAN).abs() / STD < 0.05).all()
    ratio = x.std(0) / STD
    assert (ratio < 1.03).all() and (ratio > 1 - std_tolerance).all()


@pytest.mark.parametrize("prediction", ["x0", "eps"])
@pytest.mark.parametrize(("steps", "spacing"), [(1000, "linear"), (25, "linear"), (25, "sqrt")])
def test_ddim_on_standard_normal_data_is_the_product_of_angle_cosines(prediction: str, steps: int,
                                                                      spacing: str) -> None:
    """For x0 ~ N(0, 1), write sqrt(alpha_bar) = cos(theta): the optimal x0_hat is cos(theta) x_t and
    eps_hat sin(theta) x_t, so each DDIM step multiplies x by cos(theta_t - theta_{t-1}), exactly. The
    cosine schedule's theta is nearly linear in t, so linear spacing makes the angles nearly equal, which
    shrinks least (0.950 at 25 steps); sqrt spacing's last step spans 0.33 rad (0.910)."""
    base = make_schedule("cosine", 1000)
    schedule = respace(base, steps, spacing)

    def model_fn(x_t: Tensor, t: Tensor) -> Tensor:
        a = base.alphas_cumprod[t].sqrt()[:, None]
        return a * x_t if prediction == "x0" else (1 - a**2).sqrt() * x_t

    noise = torch.randn(64, 3, generator=seeded(5), dtype=torch.float64)
    x = ddim_sample(model_fn, (64, 3), schedule, prediction=prediction, noise=noise)
    theta = torch.cat([torch.zeros(1, dtype=torch.float64), schedule.alphas_cumprod.sqrt().arccos()])
    factor = torch.cos(theta[1:] - theta[:-1]).prod()
    torch.testing.assert_close(x, factor * noise, rtol=1e-6, atol=1e-9)
    expected = {1000: 0.999, 25: {"linear": 0.950, "sqrt": 0.910}[spacing]}[steps]
    assert float(factor) == pytest.approx(expected, abs=1e-3)


def exact_ode_solution(base: Schedule, noise: Tensor) -> Tensor:
    """Where the probability-flow ODE takes x_T = ``noise`` for independent x0_d ~ N(MEAN_d, STD_d^2):
    the flow maps quantile to quantile, and x_T ~ N(a MEAN, a^2 STD^2 + b^2) at the noisiest step."""
    alpha_bar = base.alphas_cumprod[-1]
    return MEAN + STD * (noise - alpha_bar.sqrt() * MEAN) / (alpha_bar * STD**2 + 1 - alpha_bar).sqrt()


def ode_error(sampler: str, kind: str, prediction: str, steps: int) -> float:
    """The largest per-dimension RMS distance (in data standard deviations) of a deterministic sampler's
    samples from the exact ODE solution of their initial noise, with the exact denoiser."""
    base = make_schedule(kind, 1000)
    noise = torch.randn(4000, 4, generator=seeded(), dtype=torch.float64)
    x = sample(sampler, independent_denoiser(base, prediction), noise.shape, respace(base, steps),
               prediction=prediction, noise=noise)
    return float(((x - exact_ode_solution(base, noise)).pow(2).mean(0).sqrt() / STD).max())


@pytest.mark.parametrize("kind", ["linear", "cosine"])
@pytest.mark.parametrize("prediction", ["x0", "eps"])
@pytest.mark.parametrize("steps", [10, 25])
def test_dpmpp_lands_nearer_the_exact_ode_solution_than_ddim(kind: str, prediction: str, steps: int) -> None:
    """DPM-Solver++(2M) and DDIM (eta 0) both solve the probability-flow ODE; at equal steps the
    second-order solver is closer to its exact solution, known in closed form for Gaussian data."""
    dpmpp, ddim = ode_error("dpmpp", kind, prediction, steps), ode_error("ddim", kind, prediction, steps)
    assert dpmpp < 0.8 * ddim, (dpmpp, ddim)


@pytest.mark.parametrize("kind", ["linear", "cosine"])
def test_dpmpp_converges_at_second_order(kind: str) -> None:
    """Doubling the steps divides a second-order solver's error by about 4 and DDIM's by about 2."""
    assert ode_error("dpmpp", kind, "x0", 25) / ode_error("dpmpp", kind, "x0", 50) > 3.0
    ddim_ratio = ode_error("ddim", kind, "x0", 25) / ode_error("ddim", kind, "x0", 50)
    assert 1.7 < ddim_ratio < 2.3


def test_dpmpp_with_10_steps_recovers_gaussian_data_as_ddim_does_with_25() -> None:
    base = make_schedule("cosine", 1000)
    noise = torch.randn(20_000, 4, generator=seeded())
    run = lambda name, steps: sample(name, independent_denoiser(base, "eps"), noise.shape,  # noqa: E731
                                     respace(base, steps), prediction="eps", noise=noise)
    dpmpp, ddim = run("dpmpp", 10), run("ddim", 25)
    assert ((dpmpp.mean(0) - MEAN).abs() / STD < 0.05).all()
    assert (dpmpp.std(0) / STD - 1).abs().max() <= (ddim.std(0) / STD - 1).abs().max() + 0.01


def test_dpmpp_first_steps_are_ddim_steps() -> None:
    """With 2 steps the solver never extrapolates (first order at the first and final steps): it is DDIM."""
    base = make_schedule("cosine", 1000)
    noise = torch.randn(50, 4, generator=seeded(2))
    model_fn = independent_denoiser(base, "x0")
    schedule = respace(base, 2)
    torch.testing.assert_close(dpmpp_sample(model_fn, (50, 4), schedule, prediction="x0", noise=noise),
                               ddim_sample(model_fn, (50, 4), schedule, prediction="x0", noise=noise))


def test_ddim_eta_zero_is_deterministic_given_the_noise() -> None:
    base = make_schedule("cosine", 1000)
    schedule, model_fn = respace(base, 25), independent_denoiser(base, "eps")
    noise = torch.randn(100, 4, generator=seeded(9))
    first = ddim_sample(model_fn, (100, 4), schedule, prediction="eps", noise=noise, generator=seeded(1))
    second = ddim_sample(model_fn, (100, 4), schedule, prediction="eps", noise=noise, generator=seeded(2))
    stochastic = ddim_sample(
        model_fn, (100, 4), schedule, prediction="eps", eta=1.0, noise=noise, generator=seeded(2)
    )
    assert torch.equal(first, second)
    assert not torch.allclose(first, stochastic)


def test_ddim_eta_one_is_ddpm() -> None:
    base = make_schedule("linear", 1000)
    schedule, model_fn = respace(base, 50), independent_denoiser(base, "x0")
    ddpm = ddpm_sample(model_fn, (500, 4), schedule, prediction="x0", generator=seeded(4))
    ddim = ddim_sample(model_fn, (500, 4), schedule, prediction="x0", eta=1.0, generator=seeded(4))
    torch.testing.assert_close(ddim, ddpm, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("sampler", ["ddpm", "ddim", "dpmpp"])
def test_callback_and_model_see_every_step_with_original_timesteps(sampler: str) -> None:
    base = make_schedule("cosine", 1000)
    schedule = respace(base, 25)
    seen_t: list[int] = []
    calls: list[tuple[int, int]] = []

    def model_fn(x_t: Tensor, t: Tensor) -> Tensor:
        seen_t.append(int(t[0]))
        return torch.zeros_like(x_t)

    def callback(step_index: int, num_steps: int, x_t: Tensor, x0_hat: Tensor) -> None:
        assert x_t.shape == x0_hat.shape == (3, 2)
        calls.append((step_index, num_steps))

    sample(sampler, model_fn, (3, 2), schedule, prediction="x0", callback=callback)
    assert calls == [(i, 25) for i in range(25)]
    assert seen_t == schedule.timesteps.flip(0).tolist()


def test_clip_x0_bounds_the_estimate() -> None:
    schedule = respace(make_schedule("cosine", 1000), 10)
    x = ddpm_sample(lambda x_t, t: torch.full_like(x_t, 10.0), (4, 2), schedule, prediction="x0", clip_x0=1.0)
    torch.testing.assert_close(x, torch.ones(4, 2))


def test_sampling_keeps_no_autograd_graph() -> None:
    layer = torch.nn.Linear(2, 2)
    x = ddim_sample(lambda x_t, t: layer(x_t), (3, 2), respace(make_schedule(), 5), prediction="eps")
    assert not x.requires_grad


def test_sampler_arguments_are_checked() -> None:
    schedule = make_schedule("linear", 10)
    model_fn = independent_denoiser(schedule, "x0")
    with pytest.raises(ValueError, match="unknown sampler 'euler'"):
        sample("euler", model_fn, (2, 4), schedule, prediction="x0")
    with pytest.raises(ValueError, match=r"initial noise has shape \(3, 4\), expected \(2, 4\)"):
        ddpm_sample(model_fn, (2, 4), schedule, prediction="x0", noise=torch.zeros(3, 4))


# guidance


def linear_model(weight: float, shift: float) -> Callable:
    return lambda x_t, t: weight * x_t + shift + 1e-3 * t[:, None].to(x_t.dtype)


def test_cfg_endpoints_are_exact_and_the_middle_is_the_mix() -> None:
    x, t = torch.randn(5, 3, generator=seeded()), torch.arange(5)
    cond, uncond = linear_model(1.3, 0.7), linear_model(-0.4, 2.0)
    assert torch.equal(cfg(cond, uncond, 1.0)(x, t), cond(x, t))
    assert torch.equal(cfg(cond, uncond, 0.0)(x, t), uncond(x, t))
    torch.testing.assert_close(cfg(cond, uncond, 2.5)(x, t), cond(x, t) + 1.5 * (cond(x, t) - uncond(x, t)))
    torch.testing.assert_close(interpolate(cond, uncond, 0.5)(x, t), (cond(x, t) + uncond(x, t)) / 2)


def test_cfg_on_eps_equals_cfg_on_x0() -> None:
    schedule = make_schedule("cosine", 1000)
    x, t = torch.randn(5, 3, generator=seeded(), dtype=torch.float64), torch.tensor([0, 10, 400, 800, 999])
    eps_cond, eps_uncond = linear_model(0.9, 0.1), linear_model(0.2, -0.5)

    def x0_of(eps_fn: Callable) -> Callable:
        return lambda x_t, t: eps_to_x0(schedule, x_t, t, eps_fn(x_t, t))

    via_eps = eps_to_x0(schedule, x, t, cfg(eps_cond, eps_uncond, 3.0)(x, t))
    via_x0 = cfg(x0_of(eps_cond), x0_of(eps_uncond), 3.0)(x, t)
    torch.testing.assert_close(via_eps, via_x0)


def test_cfg_batched_runs_one_forward_and_matches_cfg() -> None:
    x, t = torch.randn(4, 3, generator=seeded()), torch.arange(4)
    conditions = torch.randn(8, 3, generator=seeded(1))  # rows 0-3: c, rows 4-7: c_null
    batches: list[int] = []

    def denoise(x_t: Tensor, t: Tensor, condition: Tensor) -> Tensor:
        batches.append(len(x_t))
        return x_t * condition + t[:, None]

    guided = cfg_batched(denoise, conditions, 2.0)(x, t)
    assert batches == [8]
    separate = cfg(
        lambda x_t, t: denoise(x_t, t, conditions[:4]), lambda x_t, t: denoise(x_t, t, conditions[4:]), 2.0
    )
    torch.testing.assert_close(guided, separate(x, t))


# inpainting


@pytest.mark.parametrize("sampler", ["ddpm", "ddim", "dpmpp"])
def test_inpainting_keeps_known_frames_and_leaves_independent_ones_alone(sampler: str) -> None:
    """A seed pose: the first 2 of 6 frames known, (B, T, J, C) samples of independent Gaussians."""
    base = make_schedule("cosine", 1000)
    shape = (4000, 6, 3, 4)
    seed_values = torch.randn(1, 6, 3, 4, generator=seeded(7))
    frames_known = (torch.arange(6) < 2).reshape(1, 6, 1, 1)
    known = Known(seed_values, frames_known)
    x = sample(
        sampler,
        independent_denoiser(base, "eps"),
        shape,
        respace(base, 50),
        prediction="eps",
        known=known,
        generator=seeded(),
    )
    assert torch.equal(x[:, :2], seed_values[:, :2].expand(4000, 2, 3, 4))
    free = x[:, 2:].reshape(-1, 4)
    assert ((free.mean(0) - MEAN).abs() / STD < 0.05).all()
    assert ((free.std(0) / STD - 1).abs() < 0.12).all()


@pytest.mark.parametrize("sampler", ["ddpm", "ddim", "dpmpp"])
def test_inpainting_moves_the_unknown_part_towards_its_conditional(sampler: str) -> None:
    """x0 ~ N(m, [[1, rho], [rho, 1]]) with x1 known = k: the exact conditional mean of x2 is
    m2 + rho (k - m1). Replacement only approximates it (the known part is noised independently at
    each step), so the check is loose: the mean must move from the prior's a good part of the way
    there without overshooting."""
    base = make_schedule("cosine", 1000)
    rho, k = 0.8, 1.5
    mean, cov = torch.tensor([0.5, -1.0]), torch.tensor([[1.0, rho], [rho, 1.0]])
    model_fn = gaussian_denoiser(base, "x0", mean, cov)
    known = Known(torch.tensor([k, 0.0]), torch.tensor([True, False]))
    x = sample(
        sampler, model_fn, (20_000, 2), respace(base, 100), prediction="x0", known=known, generator=seeded()
    )
    assert (x[:, 0] == k).all()
    conditional = mean[1] + rho * (k - mean[0])
    moved = (x[:, 1].mean() - mean[1]) / (conditional - mean[1])
    assert 0.3 < moved < 1.05


def test_one_generator_per_row_draws_each_row_as_if_alone():
    generators = [torch.Generator().manual_seed(seed) for seed in (5, 6, 7)]
    batch = gaussian((3, 4, 2), generators, "cpu")
    for row, seed in zip(batch, (5, 6, 7), strict=True):
        torch.testing.assert_close(row, torch.randn((4, 2), generator=torch.Generator().manual_seed(seed)))
    with pytest.raises(ValueError, match="2 generators for a batch of 3"):
        gaussian((3, 4), generators[:2], "cpu")


@pytest.mark.parametrize("sampler", ["ddim", "dpmpp"])
def test_a_known_function_ties_one_row_to_the_other_rows_estimate(sampler: str) -> None:
    """A KnownFn gets the previous step's x0 estimate (None at the first step; the last step's for the
    final paste): here row 1's first 2 frames follow row 0's frames 4-5, so the result has them equal."""
    base = make_schedule("cosine", 1000)
    schedule = respace(base, 10)
    seen: list[Tensor | None] = []
    mask = torch.zeros(2, 6, 3, 4)
    mask[1, :2] = 1.0

    def tie(previous: Tensor | None) -> Known | None:
        seen.append(previous)
        if previous is None:
            return None
        values = torch.zeros(2, 6, 3, 4)
        values[1, :2] = previous[0, 4:6]
        return Known(values, mask)

    x = sample(sampler, independent_denoiser(base, "x0"), (2, 6, 3, 4), schedule, prediction="x0", known=tie,
               generator=seeded(3))
    assert seen[0] is None and all(p is not None for p in seen[1:])
    assert len(seen) == schedule.num_steps + 1
    torch.testing.assert_close(x[1, :2], seen[-1][0, 4:6], rtol=0, atol=0)
    assert not torch.equal(x[1, 2:4], x[0, 4:6])  # the untied frames stay the row's own
