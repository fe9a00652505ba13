"""Learned speech encoders: window stitching, tiny transformers models, and the shipped Whisper."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

from ohgesture.errors import ConfigError, InputFileError
from ohgesture.features.audio import load_audio
from ohgesture.features.cache import FeatureCache
from ohgesture.features.speech_encoder import (
    ENCODER_NAMES,
    crossfade_weights,
    make_speech_encoder,
    window_starts,
)

SR = 16000
HIDDEN, LAYERS = 32, 2


def speechlike(seconds: float, seed: int = 0) -> np.ndarray:
    """Noise with a slow random envelope: cheap audio that varies over time."""
    rng = np.random.default_rng(seed)
    n, knots = round(seconds * SR), max(2, round(seconds * 4))
    envelope = np.interp(np.arange(n), np.linspace(0, n, knots), rng.uniform(0, 1, knots))
    return (0.1 * envelope * rng.standard_normal(n)).astype(np.float32)


# ---- windows ------------------------------------------------------------------------------------


@pytest.mark.parametrize("num_frames", [1, 1499, 1500, 1501, 2499, 2500, 2600, 3500, 9999])
def test_windows_are_full_cover_everything_and_overlap_enough(num_frames):
    window, overlap = 1500, 500
    starts = window_starts(num_frames, window, overlap)
    assert starts[0] == 0 and min(starts[-1] + window, num_frames) == num_frames
    if num_frames > window:
        assert starts[-1] + window == num_frames  # the last window is full too
        assert all(b - a <= window - overlap for a, b in itertools.pairwise(starts))
        assert all(b > a for a, b in itertools.pairwise(starts))


@pytest.mark.parametrize("num_frames", [1600, 2600, 3500, 5000])
def test_crossfade_weights_cover_every_frame_and_sum_to_one_before_the_last_window(num_frames):
    window, overlap = 1500, 500
    starts = window_starts(num_frames, window, overlap)
    total = np.zeros(num_frames)
    for start in starts:
        total[start : start + window] += crossfade_weights(
            window, overlap, first=start == 0, last=start + window == num_frames
        )
    assert total.min() >= 1.0 - 1e-9  # never a frame that no window vouches for
    np.testing.assert_allclose(total[: starts[-1]], 1.0)  # regular overlaps: a true cross-fade


def test_crossfade_weights_ramp_linearly_at_shared_edges():
    weights = crossfade_weights(10, 4, first=False, last=False)
    np.testing.assert_allclose(weights, [0.125, 0.375, 0.625, 0.875, 1, 1, 0.875, 0.625, 0.375, 0.125])
    np.testing.assert_array_equal(crossfade_weights(10, 4, first=True, last=True), 1.0)


# ---- tiny transformers models -------------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny_models(tmp_path_factory):
    """A randomly initialised wav2vec2, WavLM and HuBERT (32-d, 2 layers), saved as users' folders are."""
    from transformers import (
        HubertConfig,
        HubertModel,
        Wav2Vec2Config,
        Wav2Vec2FeatureExtractor,
        Wav2Vec2Model,
        WavLMConfig,
        WavLMModel,
    )

    small = dict(
        hidden_size=HIDDEN,
        num_hidden_layers=LAYERS,
        num_attention_heads=2,
        intermediate_size=64,
        conv_dim=(16,) * 7,
        num_conv_pos_embeddings=16,
        num_conv_pos_embedding_groups=2,
    )
    folders = {}
    for name, config_class, model_class in [
        ("wav2vec2", Wav2Vec2Config, Wav2Vec2Model),
        ("wavlm", WavLMConfig, WavLMModel),
        ("hubert", HubertConfig, HubertModel),
    ]:
        torch.manual_seed(0)
        folder = tmp_path_factory.mktemp(name)
        model_class(config_class(**small)).save_pretrained(folder)
        Wav2Vec2FeatureExtractor().save_pretrained(folder)
        folders[name] = folder
    return folders


def direct_hidden_states(folder, audio: np.ndarray) -> tuple[torch.Tensor, ...]:
    """The model's hidden states computed with transformers alone, as a reference."""
    from transformers import AutoModel

    model = AutoModel.from_pretrained(folder).eval()
    values = (audio - audio.mean()) / np.sqrt(audio.var() + 1e-7)  # the extractor's do_normalize
    with torch.inference_mode():
        return model(torch.from_numpy(values[None]), output_hidden_states=True).hidden_states


@pytest.mark.parametrize("name", ["wav2vec2", "wavlm", "hubert"])
def test_transformers_encoder_equals_the_models_hidden_states(tiny_models, name):
    audio = speechlike(3.0)
    reference = direct_hidden_states(tiny_models[name], audio)
    for layer in (0, 1, None):
        encoder = make_speech_encoder(name, tiny_models[name], layer=layer)
        assert encoder.dim == HIDDEN and encoder.rate_hz == 50.0
        encoded = encoder.encode(audio)
        assert encoded.shape == (150, HIDDEN) and encoded.dtype == np.float32
        expected = reference[LAYERS if layer is None else layer][0].numpy()  # (149, 32): conv trims a frame
        np.testing.assert_allclose(encoded[:149], expected, atol=1e-5)
        np.testing.assert_array_equal(encoded[149], encoded[148])  # edge-padded to duration * 50


def test_very_short_audio_still_gives_its_frames(tiny_models):
    encoder = make_speech_encoder("wav2vec2", tiny_models["wav2vec2"])
    assert encoder.encode(speechlike(0.1)).shape == (5, HIDDEN)
    assert encoder.encode(speechlike(0.1)[:100]).shape == (1, HIDDEN)  # under one 20 ms frame


def test_long_audio_is_each_window_alone_outside_the_overlaps(tiny_models):
    encoder = make_speech_encoder("wav2vec2", tiny_models["wav2vec2"])
    encoder.window_s, encoder.overlap_s = 3.0, 1.0  # the 10 s / 2 s layout, smaller
    audio = speechlike(7.0)
    stitched = encoder.encode(audio)
    assert stitched.shape == (350, HIDDEN)
    alone = [encoder.encode(audio[start * 320 : (start + 150) * 320]) for start in (0, 100, 200)]
    np.testing.assert_allclose(stitched[:100], alone[0][:100], atol=1e-6)
    np.testing.assert_allclose(stitched[150:200], alone[1][50:100], atol=1e-6)
    np.testing.assert_allclose(stitched[250:], alone[2][50:], atol=1e-6)
    # Inside an overlap each frame is a blend w * A + (1 - w) * B, w falling steadily from 1 to 0.
    a, b, mixed = alone[0][100:], alone[1][:50], stitched[100:150]
    w = np.sum((mixed - b) * (a - b), axis=1) / np.sum((a - b) ** 2, axis=1)
    np.testing.assert_allclose(mixed, w[:, None] * a + (1 - w[:, None]) * b, atol=1e-5)
    assert np.all(np.diff(w) < 0) and w[0] > 0.98 and w[-1] < 0.02


def test_features_interpolate_to_the_motion_frames(tiny_models):
    encoder = make_speech_encoder("hubert", tiny_models["hubert"])
    audio = speechlike(2.0)
    encoded = encoder.encode(audio)
    at_25 = encoder.features(audio, fps=25)  # frame k at time k/25 = encoder frame 2k
    np.testing.assert_allclose(at_25, encoded[::2], atol=1e-6)
    at_30 = encoder.features(audio, fps=30, num_frames=70)
    assert at_30.shape == (70, HIDDEN)
    np.testing.assert_allclose(at_30[3], encoded[5], atol=1e-6)  # 3/30 s = 5/50 s


def test_features_cache_is_keyed_by_model_and_layer(tiny_models, tmp_path):
    cache = FeatureCache(tmp_path)
    audio = speechlike(1.0)
    last = make_speech_encoder("wavlm", tiny_models["wavlm"])
    first = make_speech_encoder("wavlm", tiny_models["wavlm"], layer=0)
    uncached = last.features(audio, 20)
    np.testing.assert_array_equal(last.features(audio, 20, cache=cache), uncached)
    np.testing.assert_array_equal(last.features(audio, 20, cache=cache), uncached)
    np.testing.assert_array_equal(last.features(audio, 30, cache=cache), last.features(audio, 30))
    assert len(list(tmp_path.rglob("*.npy"))) == 1  # one native-rate encoding serves both fps
    first.features(audio, 20, cache=cache)
    assert len(list(tmp_path.rglob("*.npy"))) == 2


# ---- bad input ----------------------------------------------------------------------------------


def test_missing_or_non_model_directory_names_the_path(tmp_path):
    missing = tmp_path / "no_such_model"
    with pytest.raises(InputFileError, match=r"no_such_model.*not found"):
        make_speech_encoder("wavlm", missing)
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "notes.txt").write_text("not a model")
    with pytest.raises(InputFileError, match=r"junk.*not a transformers wav2vec2 model"):
        make_speech_encoder("wav2vec2", junk)
    with pytest.raises(InputFileError, match=r"junk.*no model\.bin"):
        make_speech_encoder("whisper", junk)


def test_wrong_names_layers_and_arguments_are_config_errors(tiny_models):
    with pytest.raises(ConfigError, match="holds a 'wav2vec2' model, not 'hubert'"):
        make_speech_encoder("hubert", tiny_models["wav2vec2"])
    with pytest.raises(ConfigError, match=r"layer 3 does not exist; choose 0\.\.2"):
        make_speech_encoder("wav2vec2", tiny_models["wav2vec2"], layer=3)
    with pytest.raises(ConfigError, match="needs a local model directory"):
        make_speech_encoder("wavlm")
    with pytest.raises(ConfigError, match="only its last layer"):
        make_speech_encoder("whisper", layer=2)
    with pytest.raises(ConfigError, match="whisper, wav2vec2, wavlm, hubert"):
        make_speech_encoder("mfcc")
    assert ENCODER_NAMES == ("whisper", "wav2vec2", "wavlm", "hubert")


# ---- the shipped Whisper tiny.en ----------------------------------------------------------------


@pytest.fixture(scope="module")
def whisper():
    return make_speech_encoder("whisper")


def test_the_encoder_is_loaded_once_per_process(whisper, tiny_models):
    """Pipelines and preprocessing ask for their encoder per call or take: they get the same one."""
    assert make_speech_encoder("whisper", None, None, "cpu") is whisper
    path = tiny_models["wavlm"]
    assert make_speech_encoder("wavlm", str(path), 1) is make_speech_encoder("wavlm", path, layer=1)
    assert make_speech_encoder("wavlm", path, layer=2) is not make_speech_encoder("wavlm", path, layer=1)


def test_whisper_encodes_speech_at_50_hz(whisper, data_dir):
    audio = load_audio(data_dir / "praatio_speech" / "bobby_16bit_16khz.wav")
    assert whisper.dim == 384 and whisper.rate_hz == 50.0
    encoded = whisper.encode(audio)
    assert encoded.shape == (round(19114 / 320), 384) and np.isfinite(encoded).all()
    features = whisper.features(audio, fps=30)
    assert features.shape == (round(19114 / SR * 30), 384)
    silent = whisper.encode(np.zeros_like(audio))
    assert np.linalg.norm(encoded - silent, axis=1).mean() > 0.2 * np.linalg.norm(silent, axis=1).mean()


def test_whisper_long_audio_has_no_seams(whisper, data_dir):
    speech = load_audio(data_dir / "zeggs" / "067_Speech_2_x_1_0.wav")
    audio = np.resize(speech, 26 * SR)  # 26 s: three 10 s windows, every 8 s
    stitched = whisper.encode(audio)
    assert stitched.shape == (1300, 384)
    alone = [whisper.encode(audio[start * 320 : (start + 500) * 320]) for start in (0, 400, 800)]
    np.testing.assert_allclose(stitched[:400], alone[0][:400], atol=1e-5)
    np.testing.assert_allclose(stitched[500:800], alone[1][100:400], atol=1e-5)
    np.testing.assert_allclose(stitched[900:], alone[2][100:], atol=1e-5)
    steps = np.linalg.norm(np.diff(stitched, axis=0), axis=1)  # (1299,)
    in_overlaps = np.r_[steps[399:500], steps[799:900]]
    elsewhere = np.r_[steps[:399], steps[500:799], steps[900:]]
    assert in_overlaps.max() <= elsewhere.max()
    # A plain cut at the middle of each overlap would jump by the gap between the two windows' views.
    cut_jump = np.linalg.norm(alone[0][449] - alone[1][50])
    assert cut_jump > np.median(elsewhere)
