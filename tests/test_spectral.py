"""The spectral analyses of ``ohgesture.features.spectral`` against librosa 0.11 (the reference they
replace: models trained on features from either must see the same numbers) on real speech, and
against values worked out by hand."""

from __future__ import annotations

import librosa
import numpy as np
import pytest

from ohgesture.features import spectral
from ohgesture.features.audio import load_audio

SR, N_FFT, HOP = 16000, 1024, 160


@pytest.fixture(scope="module", params=["zeggs/067_Speech_2_x_1_0.wav", "beat/2_scott_0_1_1.wav"])
def speech(request, data_dir) -> np.ndarray:
    """12 s of a real take at 16 kHz, starting 3 s in."""
    return load_audio(data_dir / request.param)[3 * SR : 15 * SR]


@pytest.fixture(scope="module")
def log_mel(speech) -> np.ndarray:
    power = spectral.stft_power(speech, N_FFT, HOP)
    return spectral.power_to_db(spectral.mel_filterbank(SR, N_FFT, 64) @ power, amin=1e-10)


def test_power_spectrogram_is_librosas():
    audio = np.random.default_rng(0).normal(size=SR).astype(np.float32)
    expected = np.abs(librosa.stft(audio, n_fft=N_FFT, hop_length=HOP)) ** 2
    ours = spectral.stft_power(audio, N_FFT, HOP)
    assert ours.shape == expected.shape == (N_FFT // 2 + 1, 1 + SR // HOP)
    np.testing.assert_allclose(ours, expected, rtol=1e-5, atol=1e-6 * expected.max())


def test_mel_scale_is_slaneys_worked_by_hand():
    assert spectral.hz_to_mel(np.array([0.0, 500.0, 1000.0]))[:3].tolist() == pytest.approx([0.0, 7.5, 15.0])
    assert spectral.hz_to_mel(6400.0) == pytest.approx(15 + 27)  # 6.4x above 1 kHz is 27 mels more
    hz = np.array([30.0, 999.0, 1000.0, 2500.0, 7999.0])
    np.testing.assert_allclose(spectral.mel_to_hz(spectral.hz_to_mel(hz)), hz)


def test_mel_filterbank_is_librosas_with_unit_area_triangles():
    ours = spectral.mel_filterbank(SR, N_FFT, 64)
    np.testing.assert_allclose(ours, librosa.filters.mel(sr=SR, n_fft=N_FFT, n_mels=64), rtol=1e-6, atol=1e-9)
    bin_hz = SR / N_FFT  # each triangle's area in Hz is 1 (Slaney's normalisation)
    np.testing.assert_allclose(ours[10:].sum(axis=1) * bin_hz, 1.0, rtol=0.02)


def test_mfcc_is_librosas(log_mel):
    expected = librosa.feature.mfcc(S=log_mel, n_mfcc=40)
    np.testing.assert_allclose(spectral.mfcc(log_mel, 40), expected, atol=2e-3)


def test_mfcc_of_flat_bands_is_their_level_in_the_first_coefficient_only():
    flat = np.full((64, 3), -20.0, np.float32)
    coefficients = spectral.mfcc(flat, 13)
    np.testing.assert_allclose(coefficients[0], -20.0 * np.sqrt(64), rtol=1e-6)
    np.testing.assert_allclose(coefficients[1:], 0.0, atol=1e-4)


def test_frame_rms_is_librosas_and_a_sines_is_its_amplitude_over_root_two(speech):
    expected = librosa.feature.rms(y=speech, frame_length=N_FFT, hop_length=HOP)[0]
    np.testing.assert_allclose(spectral.frame_rms(speech, N_FFT, HOP), expected, rtol=1e-5, atol=1e-8)
    sine = 0.5 * np.sin(2 * np.pi * 250 * np.arange(SR) / SR).astype(np.float32)
    np.testing.assert_allclose(spectral.frame_rms(sine, N_FFT, HOP)[10:-10], 0.5 / np.sqrt(2), rtol=1e-3)


def test_yin_is_librosas_on_real_speech(speech):
    expected = librosa.yin(speech, fmin=65.0, fmax=500.0, sr=SR, frame_length=N_FFT, hop_length=HOP)
    ours = spectral.yin(speech, 65.0, 500.0, SR, N_FFT, HOP)
    assert ours.shape == expected.shape
    np.testing.assert_allclose(ours, expected, rtol=1e-5)


@pytest.mark.parametrize("hz", [90.0, 180.0, 310.0])
def test_yin_finds_the_period_of_a_harmonic_tone(hz):
    """Within 1 % (a sixth of a semitone): the difference function over a whole frame biases it a little."""
    t = np.arange(SR) / SR
    tone = sum(np.sin(2 * np.pi * hz * k * t) / k for k in (1, 2, 3)).astype(np.float32)
    np.testing.assert_allclose(spectral.yin(tone, 65.0, 500.0, SR, N_FFT, HOP)[10:-10], hz, rtol=1e-2)


def test_onset_strength_is_librosas(log_mel):
    expected = librosa.onset.onset_strength(S=log_mel, sr=SR, hop_length=HOP, n_fft=N_FFT)
    np.testing.assert_allclose(spectral.onset_strength(log_mel, N_FFT, HOP), expected, rtol=1e-5, atol=1e-6)


def test_onset_strength_reports_a_step_at_the_frame_centred_on_it():
    bands = np.zeros((4, 40), np.float32)
    bands[:, 20:] = 10.0  # a rise between analysis frames 19 and 20
    strength = spectral.onset_strength(bands, N_FFT, HOP)
    assert np.flatnonzero(strength).tolist() == [20 + N_FFT // (2 * HOP)]
    assert strength.max() == pytest.approx(10.0)


def test_onsets_are_librosas_on_real_speech(log_mel):
    strength = spectral.onset_strength(log_mel, N_FFT, HOP)
    expected = librosa.onset.onset_detect(onset_envelope=strength, sr=SR, hop_length=HOP)
    ours = spectral.onset_frames(strength, SR, HOP)
    assert len(ours) > 20
    np.testing.assert_array_equal(ours, expected)


def test_onsets_keep_30_ms_apart_and_need_to_rise_above_their_surroundings():
    strength = np.zeros(100)
    strength[[20, 22, 40, 70]] = [1.0, 1.0, 0.9, 0.05]  # 22 is 20 ms after 20; 70 too small to count
    assert spectral.onset_frames(strength, SR, HOP).tolist() == [20, 40]
    assert spectral.onset_frames(np.zeros(50), SR, HOP).tolist() == []
