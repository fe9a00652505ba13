"""The OHGesture denoiser: shapes for any length, what each condition does, its null embeddings, the
local attention's window and relative positions, padding, the loss, and that it can learn."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace

import pytest
import torch
from torch import Tensor

from ohgesture.conditioning import Conditioning
from ohgesture.diffusion import cfg, make_schedule
from ohgesture.errors import ConfigError
from ohgesture.models.layers import LocalAttention, rotary
from ohgesture.models.ohgesture import OHGesture, OHGestureConfig, masked_huber

JOINTS, CHANNELS, AUDIO, TEXT, EMOTIONS = 3, 6, 10, 7, 4
TINY = OHGestureConfig(
    latent=32, layers=2, heads=2, ff=64, window=5, emotion_dim=8, seed_dim=24, audio_dim=8, text_dim=8,
    seed_frames=4,
)  # fmt: skip


@pytest.fixture(autouse=True, scope="module")
def one_thread() -> Iterator[None]:
    """These tensors are small: one thread is many times faster than several fighting over them."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def tiny_model(seed: int = 0, config: OHGestureConfig = TINY, text_dim: int = TEXT) -> OHGesture:
    torch.manual_seed(seed)
    return OHGesture(config, JOINTS, CHANNELS, AUDIO, text_dim, EMOTIONS, num_speakers=1)


def condition(batch: int, frames: int, seed: int = 0, text: bool = True) -> Conditioning:
    g = torch.Generator().manual_seed(seed)
    return Conditioning(
        audio=torch.randn(batch, frames, AUDIO, generator=g),
        emotion=torch.arange(batch) % EMOTIONS,
        speaker=torch.zeros(batch, dtype=torch.long),
        text=torch.randn(batch, frames, TEXT, generator=g) if text else None,
        seed=torch.randn(batch, TINY.seed_frames, JOINTS, CHANNELS, generator=g),
    )


def noisy(batch: int, frames: int, seed: int = 1) -> tuple[Tensor, Tensor]:
    g = torch.Generator().manual_seed(seed)
    x_t = torch.randn(batch, frames, JOINTS, CHANNELS, generator=g)
    return x_t, torch.randint(0, 1000, (batch,), generator=g)


def everyone(batch: int) -> Tensor:
    return torch.ones(batch, dtype=torch.bool)


@pytest.mark.parametrize("frames", [1, 4, 11, 23, 88])
@pytest.mark.parametrize("text", [True, False])
def test_output_has_the_input_shape_for_any_length(frames: int, text: bool) -> None:
    model = tiny_model().eval()
    x_t, t = noisy(2, frames)
    with torch.no_grad():
        out = model(x_t, t, condition(2, frames, text=text))
    assert out.shape == x_t.shape
    assert torch.isfinite(out).all()


def test_paper_size_model_takes_a_zeggs_clip() -> None:
    model = OHGesture(OHGestureConfig(), 75, 6, audio_dim=494, text_dim=384, num_emotions=6, num_speakers=1)
    x_t = torch.randn(1, 88, 75, 6)
    cond = Conditioning(
        audio=torch.randn(1, 88, 494), emotion=torch.tensor([2]), speaker=torch.tensor([0]),
        seed=torch.randn(1, 8, 75, 6),
    )  # fmt: skip
    with torch.no_grad():
        assert model.eval()(x_t, torch.tensor([999]), cond).shape == x_t.shape


def test_emotion_changes_the_output_unless_dropped() -> None:
    model = tiny_model().eval()
    x_t, t = noisy(2, 12)
    cond = condition(2, 12)
    other = cond.with_emotion((cond.emotion + 1) % EMOTIONS)
    with torch.no_grad():
        assert not torch.allclose(model(x_t, t, cond), model(x_t, t, other), atol=1e-4)
        dropped = model(x_t, t, replace(cond, drop_emotion=everyone(2)))
        dropped_other = model(x_t, t, replace(other, drop_emotion=everyone(2)))
    torch.testing.assert_close(dropped, dropped_other, rtol=0, atol=0)


@pytest.mark.parametrize("part", ["seed", "audio", "text"])
def test_every_other_condition_changes_the_output(part: str) -> None:
    model = tiny_model().eval()
    x_t, t = noisy(2, 12)
    cond = condition(2, 12)
    changed = replace(cond, **{part: torch.randn_like(getattr(cond, part))})
    with torch.no_grad():
        assert not torch.allclose(model(x_t, t, cond), model(x_t, t, changed), atol=1e-4)


def test_null_condition_equals_dropping() -> None:
    model = tiny_model().eval()
    x_t, t = noisy(3, 9)
    cond = condition(3, 9)
    absent = replace(cond, emotion=torch.full((3,), -1), seed=None)
    masked = replace(cond, emotion=torch.full((3,), -1), seed_mask=torch.zeros(3, dtype=torch.bool))
    with torch.no_grad():
        dropped = model(x_t, t, cond.null())
        torch.testing.assert_close(model(x_t, t, absent), dropped, rtol=0, atol=0)
        torch.testing.assert_close(model(x_t, t, masked), dropped, rtol=0, atol=0)


def test_dropping_is_per_sample() -> None:
    model = tiny_model().eval()
    x_t, t = noisy(2, 9)
    cond = condition(2, 9)
    first_only = torch.tensor([True, False])
    with torch.no_grad():
        kept = model(x_t, t, cond)
        partly = model(x_t, t, replace(cond, drop_seed=first_only, drop_emotion=first_only))
        null = model(x_t, t, cond.null())
    torch.testing.assert_close(partly[1], kept[1])
    torch.testing.assert_close(partly[0], null[0])


def test_guidance_extrapolates_away_from_the_null_seed_and_emotion() -> None:
    """Eq. 1.9 by hand: gamma G(c) + (1 - gamma) G(c_null), c_null = [null, null, a, v] (the speech
    and text kept, so changing them changes the null branch too)."""
    model = tiny_model().eval()
    x_t, t = noisy(2, 15)
    cond = condition(2, 15)
    both = replace(cond, drop_seed=everyone(2), drop_emotion=everyone(2))
    with torch.no_grad():
        guided = cfg(lambda x, s: model(x, s, cond), lambda x, s: model(x, s, cond.null()), gamma=3.0)
        torch.testing.assert_close(guided(x_t, t), 3 * model(x_t, t, cond) - 2 * model(x_t, t, both))
        assert not torch.allclose(guided(x_t, t), model(x_t, t, cond), atol=1e-4)
        other_speech = replace(cond, audio=torch.randn_like(cond.audio)).null()
        assert not torch.allclose(model(x_t, t, other_speech), model(x_t, t, cond.null()), atol=1e-4)


def test_eval_mode_is_deterministic_and_training_mode_uses_dropout() -> None:
    model = tiny_model()
    x_t, t = noisy(2, 10)
    cond = condition(2, 10)
    with torch.no_grad():
        model.eval()
        torch.testing.assert_close(model(x_t, t, cond), model(x_t, t, cond), rtol=0, atol=0)
        model.train()
        assert not torch.allclose(model(x_t, t, cond), model(x_t, t, cond))


def test_padded_frames_do_not_change_the_valid_ones() -> None:
    """With frame_mask, the valid prefix comes out exactly as if the clip were that short."""
    model = tiny_model().eval()
    x_t, t = noisy(2, 20)
    cond = condition(2, 20)
    valid = 13
    frame_mask = (torch.arange(20) < valid).expand(2, 20)
    garbage = x_t.clone()
    garbage[:, valid:] = 100 * torch.randn_like(garbage[:, valid:])
    short = replace(cond, audio=cond.audio[:, :valid], text=cond.text[:, :valid])
    with torch.no_grad():
        padded = model(garbage, t, replace(cond, frame_mask=frame_mask))[:, :valid]
        alone = model(x_t[:, :valid], t, short)
    torch.testing.assert_close(padded, alone, rtol=1e-5, atol=1e-5)


def test_local_attention_sees_exactly_its_window() -> None:
    torch.manual_seed(0)
    layer = LocalAttention(width=16, heads=2, window=5, dropout=0.0)
    x = torch.randn(1, 17, 16)
    poked = x.clone()
    poked[:, 8] += 1.0
    with torch.no_grad():
        changed = (layer(poked) - layer(x)).abs().amax(dim=-1)[0] > 1e-6  # (L,)
    assert changed.tolist() == [abs(i - 8) <= 2 for i in range(17)]


def test_local_attention_positions_are_relative() -> None:
    """Prefixing frames leaves every output whose window does not reach the prefix unchanged: the
    attention depends on frame offsets only, not on absolute frame numbers."""
    torch.manual_seed(0)
    layer = LocalAttention(width=16, heads=2, window=5, dropout=0.0)
    x = torch.randn(1, 12, 16)
    prefixed = torch.cat([torch.randn(1, 7, 16), x], dim=1)
    with torch.no_grad():
        torch.testing.assert_close(layer(prefixed)[:, 7 + 2 :], layer(x)[:, 2:], rtol=1e-5, atol=1e-5)


def test_rotary_keeps_norms_and_scores_depend_on_the_offset_only() -> None:
    g = torch.Generator().manual_seed(0)
    q, k = torch.randn(6, 8, generator=g), torch.randn(6, 8, generator=g)
    positions = torch.tensor([0.0, 1, 2, 5, 9, 30])
    torch.testing.assert_close(rotary(q, positions).norm(dim=-1), q.norm(dim=-1))
    scores = rotary(q, positions) @ rotary(k, positions).T
    shifted = rotary(q, positions + 11) @ rotary(k, positions + 11).T
    torch.testing.assert_close(scores, shifted, rtol=1e-4, atol=1e-4)
    assert not torch.allclose(scores, q @ k.T, atol=1e-3)
    # pair 0 = features (0, d/2) has frequency 1: it turns by exactly the position, in radians
    unit = torch.zeros(1, 8)
    unit[0, 0] = 1.0
    expected = torch.zeros(1, 8)
    expected[0, 0], expected[0, 4] = torch.tensor(0.3).cos(), torch.tensor(0.3).sin()
    torch.testing.assert_close(rotary(unit, torch.tensor([0.3])), expected)


def test_huber_loss_values_and_frame_mask() -> None:
    """Smooth L1 with delta 1: 0.5 d^2 below 1, |d| - 0.5 above; padded frames do not count."""
    target = torch.zeros(1, 3, 1, 2)
    prediction = torch.tensor([[[[0.5, -0.5]], [[2.0, -2.0]], [[9.0, 9.0]]]])
    mask = torch.tensor([[True, True, False]])
    assert masked_huber(prediction, target, mask).item() == pytest.approx((0.125 + 1.5) / 2)
    assert masked_huber(prediction, target, None).item() == pytest.approx((0.125 + 1.5 + 8.5) / 3)


def test_training_loss_ignores_padded_frames() -> None:
    model = tiny_model().eval()
    schedule = make_schedule("cosine", 1000)
    x0, _ = noisy(2, 16)
    cond = replace(condition(2, 16), frame_mask=(torch.arange(16) < 10).expand(2, 16))
    changed = x0.clone()
    changed[:, 10:] = 5.0
    with torch.no_grad():
        first = model.training_loss(x0, cond, schedule, torch.Generator().manual_seed(3))
        second = model.training_loss(changed, cond, schedule, torch.Generator().manual_seed(3))
    torch.testing.assert_close(first["loss"], second["loss"])
    assert set(first) == {"loss", "huber_x0", "geometric"}


@pytest.mark.parametrize(("probability", "emotion_matters"), [(0.0, True), (1.0, False)])
def test_training_drops_emotion_with_its_probability(probability: float, emotion_matters: bool) -> None:
    config = replace(TINY, drop_emotion=probability, drop_seed=0.0)
    model = tiny_model(config=config).eval()
    schedule = make_schedule("cosine", 1000)
    x0, _ = noisy(4, 8)
    cond = condition(4, 8)
    with torch.no_grad():
        losses = [
            model.training_loss(x0, cond.with_emotion(torch.full((4,), e)), schedule,
                                torch.Generator().manual_seed(5))["loss"]
            for e in (0, 3)
        ]  # fmt: skip
    assert (losses[0] != losses[1]).item() == emotion_matters


@pytest.mark.parametrize(("probability", "conditions_matter"), [(0.0, True), (1.0, False)])
def test_training_drops_seed_and_emotion_together_with_drop_both(probability, conditions_matter) -> None:
    """drop_both trains the unconditional branch c_null itself: at 1 neither seed nor emotion matters
    to the loss (all samples denoised as c_null), while the independent drops are off."""
    config = replace(TINY, drop_emotion=0.0, drop_seed=0.0, drop_both=probability)
    model = tiny_model(config=config).eval()
    schedule = make_schedule("cosine", 1000)
    x0, _ = noisy(4, 8)
    cond = condition(4, 8)
    other = replace(cond.with_emotion((cond.emotion + 1) % EMOTIONS), seed=torch.randn_like(cond.seed))
    with torch.no_grad():
        first, second = (model.training_loss(x0, c, schedule, torch.Generator().manual_seed(5))["loss"]
                         for c in (cond, other))
    assert bool(first != second) == conditions_matter


def test_the_default_drops_train_the_null_branch_in_about_a_fifth_of_the_samples() -> None:
    """0.1 joint + 0.1 x 0.1 independent: P(both dropped) = 1 - 0.9 x 0.99 = 0.109 (0.01 without the
    joint drop), seen as the share of samples denoised exactly as c_null."""
    model = tiny_model().eval()
    assert (model.config.drop_seed, model.config.drop_emotion, model.config.drop_both) == (0.1, 0.1, 0.1)
    schedule = make_schedule("cosine", 1000)
    x0, _ = noisy(1, 6)
    cond = condition(1, 6)
    null_losses = 0
    with torch.no_grad():
        for draw in range(400):
            losses = [model.training_loss(x0, c, schedule, torch.Generator().manual_seed(draw))["loss"]
                      for c in (cond, cond.null())]
            null_losses += bool(losses[0] == losses[1])
    assert 0.07 < null_losses / 400 < 0.15


def test_under_bf16_autocast_the_output_and_the_loss_stay_float32() -> None:
    """The last norm and the output projection run in float32: the x0 estimate leaves the network with
    float32 precision, and the Huber loss under CPU bf16 autocast is within 2 % of the float32 one."""
    model = tiny_model().train()
    schedule = make_schedule("cosine", 1000)
    x0, t = noisy(8, 12)
    cond = condition(8, 12)
    exact = model.training_loss(x0, cond, schedule, torch.Generator().manual_seed(2))["loss"]
    with torch.autocast("cpu", dtype=torch.bfloat16):
        assert model(x0, t, cond).dtype == torch.float32
        mixed = model.training_loss(x0, cond, schedule, torch.Generator().manual_seed(2))["loss"]
    assert mixed.dtype == torch.float32
    torch.testing.assert_close(mixed, exact, rtol=0.02, atol=0)


def test_gradients_reach_every_parameter() -> None:
    """With and without text, with some samples dropped: every tensor of the model gets a gradient."""
    model = tiny_model()
    schedule = make_schedule("cosine", 1000)
    x0, _ = noisy(EMOTIONS, 8)
    some = torch.tensor([True, False, False, True])
    generator = torch.Generator().manual_seed(0)
    for text in (True, False):
        cond = replace(condition(EMOTIONS, 8, text=text), drop_seed=some, drop_emotion=some)
        model.training_loss(x0, cond, schedule, generator)["loss"].backward()
    silent = [name for name, p in model.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0]
    assert silent == []


def test_a_tiny_model_overfits_one_batch() -> None:
    model = tiny_model(config=replace(TINY, dropout=0.0))
    schedule = make_schedule("cosine", 1000)
    g = torch.Generator().manual_seed(0)
    x0 = torch.randn(4, 16, JOINTS, CHANNELS, generator=g)
    cond = condition(4, 16)

    def held_out_loss() -> float:
        with torch.no_grad():
            return model.training_loss(x0, cond, schedule, torch.Generator().manual_seed(123))["loss"].item()

    before = held_out_loss()
    optimizer = torch.optim.AdamW(model.parameters(), lr=2e-3)
    for _ in range(200):
        optimizer.zero_grad()
        model.training_loss(x0, cond, schedule, g)["loss"].backward()
        optimizer.step()
    assert held_out_loss() < before / 5


def test_inconsistent_settings_are_refused() -> None:
    with pytest.raises(ConfigError, match="latent"):
        OHGestureConfig(emotion_dim=64, seed_dim=100)
    with pytest.raises(ConfigError, match="odd"):
        OHGestureConfig(window=10)
    with pytest.raises(ConfigError, match="text_dim"):
        OHGestureConfig(text_dim=32)


def test_wrong_shapes_and_unexpected_text_are_refused() -> None:
    x_t, t = noisy(2, 9)
    cond = condition(2, 9)
    with pytest.raises(ValueError, match="text"):
        tiny_model(text_dim=0)(x_t, t, cond)
    with pytest.raises(ValueError, match="seed"):
        tiny_model()(x_t, t, replace(cond, seed=torch.randn(2, 3, JOINTS, CHANNELS)))
    with pytest.raises(ValueError, match="audio"):
        tiny_model()(x_t, t, replace(cond, audio=cond.audio[:, :5]))
