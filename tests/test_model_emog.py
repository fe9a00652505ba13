"""The EMoG JCFormer denoiser and its emotion classifier: shapes, masking, emotion control, guidance,
gradients, and learning (a fixed batch, and real ZEGGS windows)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch
from torch import nn
from torch.nn import functional

from ohgesture.conditioning import Conditioning
from ohgesture.diffusion import cfg, cfg_batched, make_schedule, q_sample
from ohgesture.errors import ConfigError
from ohgesture.models.adaln import attend
from ohgesture.models.emog import EMOTION_INTEGRATIONS, PREDICTIONS, EMoG, EMoGConfig, hidden_audio
from ohgesture.models.precision import bfloat16_copy

JOINTS, CHANNELS, AUDIO, EMOTIONS, SPEAKERS = 5, 6, 10, 3, 2
TINY = EMoGConfig(
    clip_frames=12, joint_dim=16, joint_layers=1, temporal_dim=32, temporal_layers=1, layers=2, heads=2,
    audio_dim=8, ff_mult=2, dropout=0.0,
)
SCHEDULE = make_schedule("linear", 1000)


@pytest.fixture(autouse=True)
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def tiny(integration: str = "adaln", **changes) -> EMoG:
    torch.manual_seed(0)
    config = replace(TINY, emotion_integration=integration, **changes)
    return EMoG(config, JOINTS, CHANNELS, AUDIO, 0, EMOTIONS, SPEAKERS)


def batch(size: int = 4, frames: int = 12, seed: int = 1) -> tuple[torch.Tensor, Conditioning]:
    generator = torch.Generator().manual_seed(seed)
    x = torch.randn(size, frames, JOINTS, CHANNELS, generator=generator)
    cond = Conditioning(
        audio=torch.randn(size, frames, AUDIO, generator=generator),
        emotion=torch.arange(size) % EMOTIONS,
        speaker=torch.arange(size) % SPEAKERS,
    )
    return x, cond


def trained(model: EMoG, steps: int = 3) -> EMoG:
    """The model after a few AdamW steps, so that its zero-initialised AdaLN gates are no longer zero."""
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-2)
    x0, cond = batch(seed=2)
    for step in range(steps):
        optimizer.zero_grad()
        model.training_loss(x0, cond, SCHEDULE, torch.Generator().manual_seed(step))["loss"].backward()
        optimizer.step()
    return model.eval()


@pytest.fixture(scope="module", params=[(integration, window) for integration in EMOTION_INTEGRATIONS
                                         for window in (None, 2)], ids=lambda p: f"{p[0]}-window{p[1]}")
def model(request) -> EMoG:
    torch.set_num_threads(1)
    integration, window = request.param
    return trained(tiny(integration, audio_window=window))


def steps(size: int) -> torch.Tensor:
    return torch.linspace(0, 999, size).long()


@torch.no_grad()
def test_output_has_the_input_shape_for_several_lengths(model: EMoG):
    for frames in (1, 7, 12):
        x, cond = batch(3, frames)
        assert model(x, steps(3), cond).shape == (3, frames, JOINTS, CHANNELS)


def test_inputs_that_do_not_fit_are_refused():
    model = tiny()
    x, cond = batch(2, 13)
    with pytest.raises(ValueError, match="at most clip_frames = 12"):
        model(x, steps(2), cond)
    x, cond = batch(2, 12)
    with pytest.raises(ValueError, match="audio must be"):
        model(x, steps(2), replace(cond, audio=cond.audio[:, :11]))
    with pytest.raises(ValueError, match=r"x_t must be \(B, N, 5, 6\)"):
        model(x[..., :3], steps(2), cond)
    with pytest.raises(ValueError, match="at least one valid frame"):
        model(x, steps(2), replace(cond, frame_mask=torch.zeros(2, 12, dtype=torch.bool)))


def test_bad_settings_name_the_setting():
    with pytest.raises(ConfigError, match="emotion_integration must be one of adaln"):
        EMoGConfig(emotion_integration="film")
    with pytest.raises(ConfigError, match="temporal_dim 100 must split into 8 heads"):
        EMoGConfig(temporal_dim=100)
    with pytest.raises(ConfigError, match="drop_emotion must be a probability"):
        EMoGConfig(drop_emotion=1.5)
    with pytest.raises(ConfigError, match="prediction must be one of eps, x0, v, not 'score'"):
        EMoGConfig(prediction="score")
    with pytest.raises(ConfigError, match="audio_window must be None or >= 0 frames, got -1"):
        EMoGConfig(audio_window=-1)


def test_the_audio_window_hides_far_and_padded_audio():
    padding = torch.tensor([[False, False, False, True]])  # the last frame is padding
    near = torch.tensor([[1, 1, 0, 0], [1, 1, 1, 0], [0, 1, 1, 0], [1, 1, 1, 0]], dtype=torch.bool)
    torch.testing.assert_close(hidden_audio(padding, 1, 0), ~near[None])
    in_context = torch.cat([torch.tensor([[1, 1, 1, 0]], dtype=torch.bool), near])  # the emotion token
    torch.testing.assert_close(hidden_audio(padding, 1, 1), ~in_context[None])
    assert hidden_audio(padding, None, 0) is padding


@pytest.mark.parametrize("integration", EMOTION_INTEGRATIONS)
def test_with_an_audio_window_a_frame_hears_only_the_speech_near_it(integration: str):
    """One fusion layer reads the audio once, after its self-attention: changing the speech at frame 6
    may change the output at frames 5-7 (window 1) and nowhere else."""
    model = trained(tiny(integration, layers=1, audio_window=1))
    x, cond = batch(2)
    louder = cond.audio.clone()
    louder[:, 6] += 3.0
    with torch.no_grad():
        change = (model(x, steps(2), cond) - model(x, steps(2), replace(cond, audio=louder))).abs()
    change = change.amax((0, 2, 3))  # (N,)
    assert (change[5:8] > 1e-4).all(), change
    torch.testing.assert_close(change[:5], torch.zeros(5), atol=1e-5, rtol=0)
    torch.testing.assert_close(change[8:], torch.zeros(4), atol=1e-5, rtol=0)


@torch.no_grad()
def test_masked_frames_do_not_leak_into_the_valid_ones(model: EMoG):
    x, cond = batch(2, 12)
    mask = torch.arange(12) < 8
    masked = replace(cond, frame_mask=mask.expand(2, 12))
    garbage_x = torch.where(mask[None, :, None, None], x, 100 * torch.randn_like(x))
    garbage_audio = torch.where(mask[None, :, None], cond.audio, -50.0)
    first = model(x, steps(2), masked)[:, :8]
    second = model(garbage_x, steps(2), replace(masked, audio=garbage_audio))[:, :8]
    short = model(x[:, :8], steps(2), replace(cond, audio=cond.audio[:, :8]))
    torch.testing.assert_close(first, second, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(first, short, rtol=1e-5, atol=1e-5)


@torch.no_grad()
def test_each_sample_is_denoised_on_its_own(model: EMoG):
    x, cond = batch(4)
    together = model(x, steps(4), cond)
    alone = model(x[1:2], steps(4)[1:2], Conditioning(cond.audio[1:2], cond.emotion[1:2], cond.speaker[1:2]))
    torch.testing.assert_close(together[1:2], alone, rtol=1e-5, atol=1e-5)


@torch.no_grad()
def test_emotion_changes_the_output_unless_dropped(model: EMoG):
    x, cond = batch(2)
    t = steps(2)
    calm, angry = cond.with_emotion(torch.tensor([0, 0])), cond.with_emotion(torch.tensor([2, 2]))
    assert (model(x, t, calm) - model(x, t, angry)).abs().max() > 1e-3
    torch.testing.assert_close(model(x, t, calm.null()), model(x, t, angry.null()))


@torch.no_grad()
def test_the_null_condition_is_dropping_the_emotion(model: EMoG):
    x, cond = batch(2)
    t = steps(2)
    dropped = replace(cond, drop_emotion=torch.tensor([True, True]))
    torch.testing.assert_close(model(x, t, cond.null()), model(x, t, dropped))
    assert (model(x, t, cond) - model(x, t, dropped)).abs().max() > 1e-3


@torch.no_grad()
def test_the_speech_is_heard_at_its_own_time(model: EMoG):
    """Swapping the audio of two frames changes the output: the cross-attention keys carry the time, so
    the model can place a gesture on the syllable that falls on its frame (without positions the keys
    are a set, and any reordering of the speech within the clip would give the same output)."""
    x, cond = batch()
    order = torch.arange(x.shape[1])
    order[[2, 9]] = order[[9, 2]]
    swapped = replace(cond, audio=cond.audio[:, order])
    assert not torch.allclose(model(x, steps(4), cond), model(x, steps(4), swapped), atol=1e-5)
    heard, heard_swapped = model.predict_emotion(cond.audio), model.predict_emotion(swapped.audio)
    assert torch.allclose(heard, heard_swapped, atol=1e-5)  # the classifier pools: order does not matter


@torch.no_grad()
def test_an_unknown_emotion_is_read_from_the_audio(model: EMoG):
    x, cond = batch(4)
    t = steps(4)
    heard = model.predict_emotion(cond.audio).argmax(-1)
    unknown = cond.with_emotion(torch.full((4,), -1))
    torch.testing.assert_close(model(x, t, unknown), model(x, t, cond.with_emotion(heard)))


@torch.no_grad()
def test_guidance_through_the_model(model: EMoG):
    x, cond = batch(3)
    t = steps(3)

    def conditional(x_t, t_):
        return model(x_t, t_, cond)

    def unconditional(x_t, t_):
        return model(x_t, t_, cond.null())

    by_hand = 2.5 * conditional(x, t) - 1.5 * unconditional(x, t)  # Eq. 1.9 with gamma 2.5
    torch.testing.assert_close(cfg(conditional, unconditional, gamma=2.5)(x, t), by_hand)
    torch.testing.assert_close(cfg(conditional, unconditional, gamma=0.0)(x, t), unconditional(x, t))
    assert (by_hand - conditional(x, t)).abs().max() > 1e-3  # the null branch differs
    pair = Conditioning.concat(cond, cond.null())
    torch.testing.assert_close(
        cfg_batched(model, pair, gamma=2.5)(x, t), cfg(conditional, unconditional, gamma=2.5)(x, t),
        rtol=1e-5, atol=1e-5,
    )


def test_eval_mode_is_deterministic_and_training_mode_uses_dropout():
    model = trained(tiny(dropout=0.3))
    x, cond = batch(2)
    t = steps(2)
    with torch.no_grad():
        torch.testing.assert_close(model(x, t, cond), model(x, t, cond), rtol=0, atol=0)
        model.train()
        assert (model(x, t, cond) - model(x, t, cond)).abs().max() > 1e-4


@pytest.mark.parametrize("integration", EMOTION_INTEGRATIONS)
def test_gradients_reach_every_parameter(integration: str):
    """After one update (the AdaLN gates start at zero and block their branches until then)."""
    model = trained(tiny(integration), steps=1).train()
    model.zero_grad()
    x0, cond = batch(4)
    cond = replace(cond, drop_emotion=torch.tensor([True, False, False, False]))
    model.training_loss(x0, cond, SCHEDULE, torch.Generator().manual_seed(0))["loss"].backward()
    silent = [name for name, p in model.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0]
    assert not silent


def test_the_loss_ignores_masked_frames():
    model = tiny().train()
    x0, cond = batch(2)
    mask = (torch.arange(12) < 9).expand(2, 12)
    cond = replace(cond, frame_mask=mask)
    changed_x0 = torch.where(mask[..., None, None], x0, 30.0)
    changed = replace(cond, audio=torch.where(mask[..., None], cond.audio, 7.0))
    first = model.training_loss(x0, cond, SCHEDULE, torch.Generator().manual_seed(5))
    second = model.training_loss(changed_x0, changed, SCHEDULE, torch.Generator().manual_seed(5))
    for part in ("loss", "mse", "rec", "ce"):
        torch.testing.assert_close(first[part], second[part])


def test_cross_entropy_counts_only_known_emotions():
    model = tiny(drop_emotion=0.0)
    _, cond = batch(3)
    labels = torch.tensor([2, -1, 0])
    logits = model.predict_emotion(cond.audio).detach()
    by_hand = -(torch.log_softmax(logits[0], -1)[2] + torch.log_softmax(logits[2], -1)[0]) / 2
    x0, _ = batch(3)
    parts = model.training_loss(x0, cond.with_emotion(labels), SCHEDULE, torch.Generator().manual_seed(0))
    torch.testing.assert_close(parts["ce"], by_hand)
    none = model.training_loss(x0, cond.with_emotion(torch.full((3,), -1)), SCHEDULE)
    assert none["ce"] == 0


def test_emotion_dropout_follows_its_probability():
    """With drop probability 1 every sample is denoised with the null emotion, so the label cannot
    matter to the denoising terms; with 0 it does."""
    x0, cond = batch(4)
    for probability, label_matters in ((1.0, False), (0.0, True)):
        model = trained(tiny(drop_emotion=probability), steps=2).train()
        first = model.training_loss(x0, cond, SCHEDULE, torch.Generator().manual_seed(3))
        other = cond.with_emotion((cond.emotion + 1) % EMOTIONS)
        second = model.training_loss(x0, other, SCHEDULE, torch.Generator().manual_seed(3))
        assert bool((first["mse"] - second["mse"]).abs() > 1e-6) == label_matters


def test_speaker_dropout_follows_its_probability():
    """With drop probability 1 every sample is denoised as the null speaker, so the speaker cannot
    matter to the denoising terms; with 0 it does."""
    x0, cond = batch(4)
    for probability, speaker_matters in ((1.0, False), (0.0, True)):
        model = trained(tiny(drop_speaker=probability), steps=2).train()
        first = model.training_loss(x0, cond, SCHEDULE, torch.Generator().manual_seed(3))
        other = replace(cond, speaker=(cond.speaker + 1) % SPEAKERS)
        second = model.training_loss(x0, other, SCHEDULE, torch.Generator().manual_seed(3))
        assert bool((first["mse"] - second["mse"]).abs() > 1e-6) == speaker_matters


def test_training_reaches_the_null_speaker_row():
    """Generation for an unknown speaker uses the table's null row: training must give it a gradient
    (with the default drop probability 0.1, a batch of 64 drops some speakers)."""
    model = trained(tiny(), steps=1).train()
    assert model.config.drop_speaker == 0.1
    model.zero_grad()
    x0, cond = batch(64)
    model.training_loss(x0, cond, SCHEDULE, torch.Generator().manual_seed(0))["loss"].backward()
    rows = model.speaker.table.weight.grad.abs().sum(-1)  # (speakers + 1,)
    assert (rows > 0).all()


@pytest.mark.parametrize("prediction", PREDICTIONS)
def test_under_bf16_autocast_the_output_and_the_losses_stay_float32(prediction: str):
    """The output head (final AdaLN and projection) runs in float32: eps leaves the network with
    float32 precision, and L_rec (which multiplies eps errors by up to ~157) under CPU bf16 autocast
    stays within 2 % of the float32 loss, L_mse within 2 %."""
    model = trained(tiny(prediction=prediction), steps=3).train()
    x0, cond = batch(16)
    exact = model.training_loss(x0, cond, SCHEDULE, torch.Generator().manual_seed(4))
    with torch.autocast("cpu", dtype=torch.bfloat16):
        assert model(x0, steps(16), cond).dtype == torch.float32
        mixed = model.training_loss(x0, cond, SCHEDULE, torch.Generator().manual_seed(4))
    for part in ("mse", "rec", "loss"):
        assert mixed[part].dtype == torch.float32
        torch.testing.assert_close(mixed[part], exact[part], rtol=0.02, atol=0)


@torch.no_grad()
def test_the_bfloat16_copy_holds_its_trunk_in_bfloat16_and_stays_near_float32(model: EMoG):
    """models.precision: the copy's trunk (joint, temporal and fusion Transformers) holds bfloat16
    weights, the embeddings, the classifier and the output head float32; its output is float32 and
    within 2 % of the float32 model's (bf16 keeps 3 significant digits), for full and short clips;
    the float32 model, which is trained and saved, is left as it was."""
    before = {name: value.clone() for name, value in model.state_dict().items()}
    half = bfloat16_copy(model)
    for name, parameter in half.named_parameters():
        in_trunk = name.split(".")[0] in EMoG.bfloat16_trunk
        assert parameter.dtype == (torch.bfloat16 if in_trunk else torch.float32), name
        assert not parameter.requires_grad
    for frames in (12, 7):
        x, cond = batch(8, frames)
        exact, rounded = model(x, steps(8), cond), half(x, steps(8), cond)
        assert rounded.dtype == torch.float32
        assert 0 < ((rounded - exact).norm() / exact.norm()).item() < 0.02
    for name, value in model.state_dict().items():
        assert value.dtype == torch.float32 and torch.equal(value, before[name]), name
    assert all(parameter.requires_grad for parameter in model.parameters())


@pytest.mark.parametrize("training", [True, False])
@pytest.mark.parametrize("key_width", [32, 8])
def test_attend_computes_what_torchs_multihead_attention_does(key_width: int, training: bool):
    """adaln.attend on the weights of an nn.MultiheadAttention equals the module's own forward, for
    self-attention (one projection of q, k, v) and cross-attention over narrower keys, with keys hidden
    per sample or per query; in training mode (torch's general path) and eval mode (its fast path)."""
    torch.manual_seed(0)
    attention = nn.MultiheadAttention(32, 4, kdim=key_width, vdim=key_width, batch_first=True)
    attention.train(training)
    query = torch.randn(3, 9, 32)
    context = query if key_width == 32 else torch.randn(3, 6, key_width)
    padded = torch.zeros(3, context.shape[1], dtype=torch.bool)
    padded[1, -2:] = True
    per_query = torch.rand(3, 9, context.shape[1]) < 0.4
    per_query[..., 0] = False  # every query keeps a key
    with torch.inference_mode(not training):
        for hidden in (None, padded, per_query):
            if hidden is not None and hidden.ndim == 3:
                expected = attention(query, context, context, attn_mask=hidden.repeat_interleave(4, dim=0),
                                     need_weights=False)[0]
            else:
                expected = attention(query, context, context, key_padding_mask=hidden, need_weights=False)[0]
            torch.testing.assert_close(attend(attention, query, context, hidden), expected,
                                       rtol=1e-5, atol=1e-6)


def fit(model: EMoG, x0: torch.Tensor, cond: Conditioning, steps: int, lr: float) -> list[dict[str, float]]:
    """Train on one fixed batch (same timesteps and noise every step); the loss parts of each step."""
    optimizer = torch.optim.AdamW(model.parameters(), lr=lr)
    history = []
    for _ in range(steps):
        optimizer.zero_grad()
        parts = model.training_loss(x0, cond, SCHEDULE, torch.Generator().manual_seed(0))
        parts["loss"].backward()
        optimizer.step()
        history.append({name: value.item() for name, value in parts.items()})
    return history


@pytest.mark.parametrize("prediction", PREDICTIONS)
def test_a_tiny_model_overfits_one_batch(prediction: str):
    model = tiny(drop_emotion=0.0, prediction=prediction).train()
    assert model.prediction == prediction
    x0, cond = batch(4)
    audio = cond.audio + 2.0 * functional.one_hot(cond.emotion, AUDIO)[:, None]  # the emotion is audible
    history = fit(model, x0, replace(cond, audio=audio), steps=200, lr=3e-3)
    first, last = history[0], history[-1]
    assert last["loss"] < first["loss"] / 5
    assert last["mse"] < first["mse"] / 3
    assert last["ce"] < first["ce"] / 5
    assert (model.predict_emotion(audio).argmax(-1) == cond.emotion).all()


@pytest.mark.slow
def test_fits_real_zeggs_windows(data_dir):
    from ohgesture.features.audio import acoustic_features, load_audio
    from ohgesture.motion.bvh import read_bvh
    from ohgesture.motion.representation import Representation, encode

    take = data_dir / "zeggs" / "067_Speech_2_x_1_0"
    motion = read_bvh(f"{take}_30fps.bvh")
    features = encode(motion, Representation())[300:348]  # (48, 75, 6): 1.6 s from the 10th second
    seconds = load_audio(f"{take}.wav")[16000 * 10 : 16000 * 12]
    audio = acoustic_features(seconds, motion.fps)[:48]  # (48, 110)
    mean, std = features.mean(0), features.std(0) + 1e-3
    x0 = torch.from_numpy(((features - mean) / std).reshape(4, 12, 75, 6).astype(np.float32))
    speech = torch.from_numpy(((audio - audio.mean(0)) / (audio.std(0) + 1e-3)).reshape(4, 12, -1))
    cond = Conditioning(audio=speech, emotion=torch.zeros(4, dtype=torch.long), speaker=torch.zeros(4).long())
    torch.manual_seed(0)
    model = EMoG(replace(TINY, temporal_dim=64, drop_emotion=0.0), 75, 6, speech.shape[-1], 0, 1, 1)
    history = fit(model.train(), x0, cond, steps=300, lr=2e-3)
    first, last = history[0], history[-1]
    assert last["loss"] < first["loss"] / 5
    assert last["mse"] < first["mse"] / 2


TOY = replace(TINY, clip_frames=34, joint_dim=32, temporal_dim=64, heads=4, audio_dim=32, audio_window=2,
              lambda_rec=0.1, drop_emotion=0.0)


def spike_driven(size: int, generator: torch.Generator) -> tuple[torch.Tensor, Conditioning]:
    """Clips whose joint 0, channel 0 is a smoothed copy of a spike train heard in audio channel 0 at the
    same frames; all else is still. Only the timing of the audio says where the bumps are."""
    frames = TOY.clip_frames
    spikes = (torch.rand(size, frames, generator=generator) < 0.15).float()  # (B, N)
    audio = 0.3 * torch.randn(size, frames, AUDIO, generator=generator)
    audio[..., 0] = 3 * spikes
    kernel = torch.tensor([0.25, 0.5, 1.0, 0.5, 0.25])
    bumps = functional.conv1d(spikes[:, None], kernel[None, None], padding=2)[:, 0]  # (B, N)
    x0 = torch.zeros(size, frames, JOINTS, CHANNELS)
    x0[:, :, 0, 0] = 2 * bumps - 0.5
    emotion = torch.zeros(size, dtype=torch.long)
    return x0, Conditioning(audio=audio, emotion=emotion, speaker=emotion)


@pytest.mark.slow
def test_with_an_audio_window_the_timing_of_the_speech_is_learnt():
    """With the audio in time, the noise on the driven channel is predictable; shuffled, it is not. With
    full attention (``audio_window=None``) the two errors stay equal after the same training (0.742 and
    0.740 when this test was written): the paper's cross-attention does not learn the timing this fast."""
    torch.manual_seed(0)
    model = EMoG(TOY, JOINTS, CHANNELS, AUDIO, 0, EMOTIONS, SPEAKERS)
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-3)
    generator = torch.Generator().manual_seed(1)
    for _ in range(600):
        x0, cond = spike_driven(32, generator)
        loss = model.training_loss(x0, cond, SCHEDULE, generator)["loss"]
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    x0, cond = spike_driven(256, torch.Generator().manual_seed(99))
    shuffled = replace(cond, audio=cond.audio[:, torch.randperm(TOY.clip_frames)])
    t = torch.full((256,), 100)
    noise = torch.randn(x0.shape, generator=torch.Generator().manual_seed(5))
    x_t = q_sample(SCHEDULE, x0, t, noise)
    with torch.no_grad():
        aligned, unaligned = [(model.eval()(x_t, t, c) - noise)[:, :, 0, 0].pow(2).mean().item()
                              for c in (cond, shuffled)]
    assert aligned < unaligned / 3, f"noise error {aligned:.3f} in time, {unaligned:.3f} shuffled"
