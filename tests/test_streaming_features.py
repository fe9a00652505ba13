"""Incremental speech features: the same rows however the audio arrives, final soon after their audio,
equal to the whole-file features training caches hold, and close to a single pass over the audio."""

from __future__ import annotations

import numpy as np
import pytest

from ohgesture.features.audio import AcousticSettings, _compute_acoustic, acoustic_features, load_audio
from ohgesture.features.incremental import AcousticStream, SpeechStream, speech_features
from ohgesture.features.speech_encoder import make_speech_encoder

FPS = 15.0
SR = 16000


@pytest.fixture(scope="module")
def speech(data_dir) -> np.ndarray:
    return load_audio(data_dir / "beat" / "2_scott_0_1_1.wav")[: int(23.3 * SR)]  # real speech


def ragged_push(stream, audio: np.ndarray, seed: int, largest: int, keep: int = 0) -> list[int]:
    """Push in random pieces (0 samples included), releasing all but ``keep`` final rows as they come;
    the final rows after each push."""
    rng, first, finals = np.random.default_rng(seed), 0, []
    while first < len(audio):
        size = int(rng.integers(0, largest))
        stream.push(audio[first : first + size])
        first += size
        stream.release(stream.frames - keep)
        finals.append((min(first, len(audio)), stream.frames))
    return finals


def test_acoustic_rows_are_the_whole_file_features_however_pushed(speech):
    whole = acoustic_features(speech, FPS)
    stream = AcousticStream(AcousticSettings(), FPS)
    finals = ragged_push(stream, speech, seed=0, largest=5000, keep=40)
    held = stream.frames
    stream.end(len(whole))
    assert np.array_equal(stream.store.get(held - 40, len(whole)), whole[held - 40 :])
    # rows are final once 2 s windows have 0.5 s of audio after them: at most 2.5 s behind
    assert all(frames >= round(heard / SR * FPS) - round(2.5 * FPS) for heard, frames in finals)
    # held: the rows kept (2.7 s), their window and its context (4 s), the audio not yet final (2.5 s)
    assert stream.samples.received - stream.samples.offset < 10 * SR


def test_rows_as_if_the_audio_ended_are_the_rows_of_the_cut_audio(speech):
    cut = 9 * SR + 123
    cut_frame = round(cut / SR * FPS)
    truth = acoustic_features(speech[:cut], FPS, cut_frame)
    for more in (0, 3000, 5 * SR):  # however much audio came after the cut
        stream = AcousticStream(AcousticSettings(), FPS)
        stream.push(speech[: cut + more])
        stream.release(70)
        assert np.array_equal(stream.provisional(70, cut, cut_frame), truth[70:])


def test_windowed_acoustic_features_agree_with_one_pass_over_real_speech(speech):
    settings = AcousticSettings()
    windowed = acoustic_features(speech, FPS, settings=settings)
    single = _compute_acoustic(speech, FPS, len(windowed), settings)
    for group in ("mel", "mfcc"):
        np.testing.assert_allclose(windowed[:, settings.columns(group)], single[:, settings.columns(group)],
                                   atol=1e-3)
    prosody = settings.columns("prosody")
    np.testing.assert_allclose(windowed[:, prosody][:, 0], single[:, prosody][:, 0], atol=1e-3)  # energy
    # the voicing gate and the onset picking are relative to the loudest of each stretch
    assert np.mean((windowed[:, prosody][:, 2] > 0) == (single[:, prosody][:, 2] > 0)) > 0.95
    onset_flags = settings.columns("onset").stop - 1
    assert np.mean(windowed[:, onset_flags] == single[:, onset_flags]) > 0.9


def test_speech_encoder_rows_are_the_cached_features_however_pushed(speech):
    encoder = make_speech_encoder("whisper")
    frames = round(len(speech) / SR * FPS)
    whole = speech_features(encoder, speech, FPS, frames)
    stream = SpeechStream(encoder, FPS)
    finals = ragged_push(stream, speech, seed=1, largest=40000)
    stream.end(frames)
    assert np.array_equal(np.concatenate([stream.store.get(stream.store.offset, frames)]),
                          whole[stream.store.offset :])
    assert whole.shape == (frames, encoder.dim) and np.isfinite(whole).all()
    # windows of 10 s: a row is final at most one window after its audio
    assert all(frames >= round(heard / SR * FPS) - round(10.1 * FPS) for heard, frames in finals)
    assert max(frames for _, frames in finals) > 0
    cut = 12 * SR + 77  # rows as if the audio ended there, after more audio came
    cut_frame = round(cut / SR * FPS)
    assert np.array_equal(_pushed_then_cut(encoder, speech, cut, cut_frame),
                          speech_features(encoder, speech[:cut], FPS, cut_frame)[100:])


def _pushed_then_cut(encoder, speech: np.ndarray, cut: int, cut_frame: int) -> np.ndarray:
    stream = SpeechStream(encoder, FPS)
    stream.push(speech)
    stream.release(100)
    return stream.provisional(100, cut, cut_frame)
