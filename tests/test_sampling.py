"""Sampling one clip: shapes, determinism, classifier-free guidance, emotion interpolation and their
composition, inpainting, for both model families (tiny untrained models with jittered weights)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import torch
from torch import Tensor, nn

from ohgesture.conditioning import Conditioning
from ohgesture.diffusion import Known, cfg, interpolate, make_schedule, respace, sample
from ohgesture.generation_options import DEFAULT_SAMPLER, DEFAULT_SPACING, spacing_for
from ohgesture.models.emog import EMoGConfig
from ohgesture.models.ohgesture import OHGestureConfig
from ohgesture.models.registry import build_model
from ohgesture.sampling import guidance_terms, model_shape, sample_clip, weighted_model_fn

JOINTS, CHANNELS, AUDIO, EMOTIONS, SPEAKERS, FRAMES, BATCH, SEED_FRAMES = 3, 6, 5, 4, 2, 12, 2, 4
FAMILIES = {
    "ohgesture": OHGestureConfig(latent=32, layers=1, heads=2, ff=64, window=5, emotion_dim=8, seed_dim=24,
                                 audio_dim=8, text_dim=8, dropout=0.0, seed_frames=SEED_FRAMES),
    "emog": EMoGConfig(clip_frames=FRAMES, joint_dim=16, joint_layers=1, temporal_dim=32, temporal_layers=1,
                       layers=1, heads=2, audio_dim=8, ff_mult=2, dropout=0.0),
}
SCHEDULE = {"ohgesture": make_schedule("cosine", 1000), "emog": make_schedule("linear", 1000)}
STEPS = 8


@pytest.fixture(autouse=True, scope="module")
def one_thread() -> Iterator[None]:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(params=sorted(FAMILIES), scope="module")
def family(request) -> str:
    return request.param


@pytest.fixture(scope="module")
def model(family: str) -> nn.Module:
    """A tiny model whose weights are jittered, so every condition (EMoG's zero-initialised AdaLN
    gates included) changes the output as it would after training."""
    torch.manual_seed(0)
    network = build_model(family, FAMILIES[family], num_joints=JOINTS, channels=CHANNELS, audio_dim=AUDIO,
                          text_dim=0, num_emotions=EMOTIONS, num_speakers=SPEAKERS)
    with torch.no_grad():
        for parameter in network.parameters():
            parameter.add_(0.1 * torch.randn_like(parameter))
    return network.eval()


@pytest.fixture(scope="module")
def cond() -> Conditioning:
    g = torch.Generator().manual_seed(3)
    return Conditioning(
        audio=torch.randn(BATCH, FRAMES, AUDIO, generator=g),
        emotion=torch.tensor([0, 2]),
        speaker=torch.tensor([0, 1]),
        seed=torch.randn(BATCH, SEED_FRAMES, JOINTS, CHANNELS, generator=g),
    )


def generator(seed: int = 0) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def clip(model: nn.Module, cond: Conditioning, family: str, seed: int = 0, **options) -> Tensor:
    return sample_clip(model, cond, FRAMES, SCHEDULE[family], steps=STEPS, generator=generator(seed),
                       **options)


def reference(model: nn.Module, model_fn, family: str, seed: int = 0,
              sampler: str = DEFAULT_SAMPLER) -> Tensor:
    """The diffusion core's sampler (by default the one sample_clip defaults to, on its default spacing)
    run directly on a hand-made model function."""
    return sample(sampler, model_fn, model_shape(model, BATCH, FRAMES),
                  respace(SCHEDULE[family], STEPS, spacing_for(DEFAULT_SPACING, model.prediction)),
                  prediction=model.prediction, generator=generator(seed))


def conditional(model: nn.Module, cond: Conditioning):
    return lambda x_t, t: model(x_t, t, cond)


def test_the_clip_has_the_model_shape_and_no_graph(model, cond, family):
    out = clip(model, cond, family)
    assert out.shape == (BATCH, FRAMES, JOINTS, CHANNELS)
    assert torch.isfinite(out).all() and not out.requires_grad


def test_the_same_generator_gives_the_same_clip_bit_for_bit(model, cond, family):
    assert torch.equal(clip(model, cond, family, seed=5), clip(model, cond, family, seed=5))
    assert not torch.allclose(clip(model, cond, family, seed=5), clip(model, cond, family, seed=6))


def test_ddpm_noise_comes_from_the_generator_too(model, cond, family):
    first = clip(model, cond, family, seed=1, sampler="ddpm")
    assert torch.equal(first, clip(model, cond, family, seed=1, sampler="ddpm"))
    assert not torch.allclose(first, clip(model, cond, family, seed=1, sampler="ddim", eta=0.0))


def test_the_guided_model_is_affine_in_gamma_and_gamma_one_skips_the_null_branch(model, cond, family):
    """At any x_t: gamma G(c) + (1 - gamma) G(c_null) (Eq. 1.9), against two separate forward passes;
    at gamma 1 the model runs once per step on the B conditional samples only."""
    x_t = torch.randn(BATCH, FRAMES, JOINTS, CHANNELS, generator=generator(4))
    t = torch.tensor([10, 700])
    batches = []
    handle = model.register_forward_hook(lambda module, args, output: batches.append(args[0].shape[0]))
    try:
        with torch.no_grad():
            conditional, null = model(x_t, t, cond), model(x_t, t, cond.null())
            for gamma in (0.0, 1.0, 2.0, 3.5):
                batches.clear()
                guided = weighted_model_fn(model, guidance_terms(cond, gamma))(x_t, t)
                torch.testing.assert_close(guided, gamma * conditional + (1 - gamma) * null,
                                           atol=1e-5, rtol=1e-5)
                assert batches == [BATCH if gamma in (0.0, 1.0) else 2 * BATCH]
    finally:
        handle.remove()
    assert (conditional - null).abs().max() > 1e-3


def test_guidance_matches_two_separate_forward_passes(model, cond, family):
    two_passes = cfg(conditional(model, cond), conditional(model, cond.null()), 2.5)
    expected = reference(model, two_passes, family)
    guided = clip(model, cond, family, guidance=2.5)
    torch.testing.assert_close(guided, expected, atol=1e-4, rtol=1e-4)
    assert not torch.allclose(guided, clip(model, cond, family), atol=1e-3)


@pytest.mark.parametrize("sampler", ["ddim", "dpmpp"])
def test_each_ode_sampler_takes_guidance_as_the_core_does(model, cond, family, sampler):
    two_passes = cfg(conditional(model, cond), conditional(model, cond.null()), 2.5)
    expected = reference(model, two_passes, family, sampler=sampler)
    guided = clip(model, cond, family, guidance=2.5, sampler=sampler)
    torch.testing.assert_close(guided, expected, atol=1e-4, rtol=1e-4)


def test_guidance_of_a_condition_with_everything_dropped_changes_nothing(model, cond, family):
    dropped = cond.null()
    torch.testing.assert_close(clip(model, dropped, family, guidance=3.0), clip(model, dropped, family),
                               atol=1e-4, rtol=1e-4)


def test_mix_one_is_the_first_emotion_and_mix_zero_the_second(model, cond, family):
    other = torch.tensor([3, 1])
    assert torch.equal(clip(model, cond, family, emotion_to=other, mix=1.0), clip(model, cond, family))
    second = clip(model, cond.with_emotion(other), family)
    assert torch.equal(clip(model, cond, family, emotion_to=other, mix=0.0), second)
    assert not torch.allclose(second, clip(model, cond, family), atol=1e-3)


def test_interpolation_with_guidance_is_guidance_of_the_interpolated_model(model, cond, family):
    other = torch.tensor(1)  # a scalar id serves the whole batch
    mixed = interpolate(conditional(model, cond), conditional(model, cond.with_emotion(other.expand(2))), 0.3)
    expected = reference(model, cfg(mixed, conditional(model, cond.null()), 2.0), family)
    got = clip(model, cond, family, emotion_to=other, mix=0.3, guidance=2.0)
    torch.testing.assert_close(got, expected, atol=1e-4, rtol=1e-4)


@pytest.mark.parametrize("sampler", ["ddim", "dpmpp", "ddpm"])
def test_known_frames_are_kept_exactly(model, cond, family, sampler):
    values = torch.randn(BATCH, FRAMES, JOINTS, CHANNELS, generator=generator(9))
    mask = (torch.arange(FRAMES) < 4).reshape(1, FRAMES, 1, 1)
    out = clip(model, cond, family, known=Known(values, mask), guidance=1.5, sampler=sampler)
    assert torch.equal(out[:, :4], values[:, :4])
    assert not torch.allclose(out[:, 4:], values[:, 4:])


def test_full_chain_progress_and_training_mode_restored(model, cond, family):
    short = make_schedule("cosine" if family == "ohgesture" else "linear", 30)
    seen = []
    model.train()
    sample_clip(model, cond, FRAMES, short, sampler="ddpm", steps=30, generator=generator(),
                callback=lambda i, n, x_t, x0: seen.append((i, n)))
    assert seen == [(i, 30) for i in range(30)]
    assert model.training
    model.eval()


def test_bad_arguments_are_refused(model, cond, family):
    with pytest.raises(ValueError, match="num_frames"):
        sample_clip(model, cond, FRAMES + 1, SCHEDULE[family])
    with pytest.raises(ValueError, match="emotion_to and mix"):
        clip(model, cond, family, emotion_to=torch.tensor([1, 1]))
    with pytest.raises(ValueError, match="unknown sampler"):
        clip(model, cond, family, sampler="euler")
