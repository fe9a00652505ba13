"""The spectral analyses the acoustic features are made of, in numpy: STFT power, Slaney mel bands,
decibels, MFCC, frame RMS, YIN pitch, spectral-flux onset strength and onset picking.

Each gives what librosa 0.11's function of the same name gives with the arguments the features use
(``tests/test_spectral.py`` compares them on real speech), so models trained on either compute the
same features. They are written here because importing librosa and starting its numba functions took
2 s of every ``ohgesture generate`` (a third of the start-up), for a few lines of array arithmetic each.
Frames are centred: frame ``i`` covers the samples around ``i * hop``, the audio padded with zeros.
"""

from __future__ import annotations

import numpy as np
import scipy.fft
from numpy.lib.stride_tricks import sliding_window_view


def centred_frames(audio: np.ndarray, frame_length: int, hop: int) -> np.ndarray:
    """``(N, frame_length)`` views of ``audio`` padded with ``frame_length // 2`` zeros on each side,
    frame ``i`` starting at sample ``i * hop`` of the padded audio (``N = 1 + len(audio) // hop``)."""
    padded = np.pad(audio, frame_length // 2)
    return sliding_window_view(padded, frame_length)[::hop]


def stft_power(audio: np.ndarray, n_fft: int, hop: int) -> np.ndarray:
    """``(n_fft // 2 + 1, N)`` power spectrogram with a periodic Hann window of ``n_fft`` samples."""
    window = np.hanning(n_fft + 1)[:-1]  # periodic: the DFT-even window
    # float64 transform stored as complex64, the precision librosa gives the faint bands' decibels
    frames = centred_frames(audio, n_fft, hop) * window  # (N, n_fft)
    spectrum = scipy.fft.rfft(frames, axis=1).astype(np.complex64)  # (N, F)
    return (np.abs(spectrum) ** 2).T


_LINEAR_HZ_PER_MEL = 200.0 / 3.0  # Slaney's scale: linear to 1 kHz (15 mels), logarithmic above
_LOG_START_HZ = 1000.0
_LOG_START_MEL = _LOG_START_HZ / _LINEAR_HZ_PER_MEL
_LOG_STEP = np.log(6.4) / 27.0


def hz_to_mel(hz: np.ndarray) -> np.ndarray:
    """Slaney's mel scale (Auditory Toolbox): ``f / (200/3)`` below 1 kHz, logarithmic above."""
    hz = np.asarray(hz, dtype=np.float64)
    above = np.log(np.maximum(hz, _LOG_START_HZ) / _LOG_START_HZ) / _LOG_STEP + _LOG_START_MEL
    return np.where(hz >= _LOG_START_HZ, above, hz / _LINEAR_HZ_PER_MEL)


def mel_to_hz(mel: np.ndarray) -> np.ndarray:
    """The inverse of :func:`hz_to_mel`."""
    mel = np.asarray(mel, dtype=np.float64)
    above = _LOG_START_HZ * np.exp(_LOG_STEP * (np.maximum(mel, _LOG_START_MEL) - _LOG_START_MEL))
    return np.where(mel >= _LOG_START_MEL, above, mel * _LINEAR_HZ_PER_MEL)


def mel_filterbank(sr: int, n_fft: int, n_mels: int) -> np.ndarray:
    """``(n_mels, n_fft // 2 + 1)`` triangular filters on Slaney's mel scale from 0 Hz to ``sr / 2``,
    each scaled to unit area (Slaney's normalisation: 2 / bandwidth in Hz)."""
    edges = mel_to_hz(np.linspace(hz_to_mel(0.0), hz_to_mel(sr / 2), n_mels + 2))  # (M + 2,)
    bins = np.fft.rfftfreq(n_fft, 1.0 / sr)  # (F,)
    rising = (bins - edges[:-2, None]) / np.diff(edges)[:-1, None]  # (M, F)
    falling = (edges[2:, None] - bins) / np.diff(edges)[1:, None]
    triangles = np.maximum(0.0, np.minimum(rising, falling))
    return (triangles * (2.0 / (edges[2:] - edges[:-2]))[:, None]).astype(np.float32)


def power_to_db(power: np.ndarray, amin: float) -> np.ndarray:
    """``10 log10(max(power, amin))``: decibels relative to 1, floored at ``amin``."""
    return 10.0 * np.log10(np.maximum(power, amin))


def mfcc(log_mel: np.ndarray, n_mfcc: int) -> np.ndarray:
    """``(n_mfcc, N)`` first coefficients of the orthonormal DCT-II of ``log_mel`` ``(M, N)`` over bands."""
    bands = log_mel.shape[0]
    k = np.arange(n_mfcc)[:, None]
    basis = np.cos(np.pi * k * (2 * np.arange(bands) + 1) / (2 * bands)) * np.sqrt(2.0 / bands)  # (K, M)
    basis[0] /= np.sqrt(2.0)
    return (basis @ log_mel).astype(log_mel.dtype)


def frame_rms(audio: np.ndarray, frame_length: int, hop: int) -> np.ndarray:
    """``(N,)`` root mean square of each centred frame of the samples."""
    frames = centred_frames(audio, frame_length, hop)
    return np.sqrt(np.mean(np.abs(frames) ** 2, axis=1))


def _normalised_difference(frames: np.ndarray, min_period: int, max_period: int) -> np.ndarray:
    """``(P, N)`` YIN's cumulative mean normalised difference (de Cheveigné and Kawahara 2002, eq. 8)
    at periods ``min_period..max_period``, of float32 ``frames`` ``(N, L)``.

    The difference (eq. 6) comes from the frame's autocorrelation: ``d(k) = 2 (r(0) - r(k)) - E(k - 1)``
    with ``E(j)`` the energy of the frame's first ``j + 1`` samples.
    """
    n_pad = scipy.fft.next_fast_len(2 * frames.shape[1] - 1, real=True)
    spectrum = scipy.fft.rfft(frames, n=n_pad, axis=1)
    autocorrelation = scipy.fft.irfft(spectrum.real**2 + spectrum.imag**2, n=n_pad, axis=1)
    autocorrelation = autocorrelation[:, : max_period + 1].T  # (max_period + 1, N)
    energy = np.cumsum(np.square(frames[:, :max_period]), axis=1).T  # (max_period, N) float32
    difference = (2 * (autocorrelation[:1] - autocorrelation[1:]) - energy[:max_period]).astype(np.float32)
    running_mean = np.cumsum(difference, axis=0) / np.arange(1, max_period + 1)[:, None]  # (max_period, N)
    tiny = np.finfo(running_mean.dtype).tiny
    return difference[min_period - 1 :] / (running_mean[min_period - 1 :] + tiny)


def _parabolic_shifts(values: np.ndarray) -> np.ndarray:
    """``(P, N)`` offset of the parabola through each point and its neighbours along axis 0 to its
    extremum, 0 where that lies beyond a neighbour and at both ends."""
    shifts = np.zeros_like(values)
    curvature = values[2:] + values[:-2] - 2 * values[1:-1]
    slope = (values[2:] - values[:-2]) / 2
    inside = np.abs(slope) < np.abs(curvature)
    shifts[1:-1] = np.where(inside, -slope / np.where(inside, curvature, 1.0), 0.0)
    return shifts


def yin(audio: np.ndarray, fmin: float, fmax: float, sr: int, frame_length: int, hop: int,
        threshold: float = 0.1) -> np.ndarray:
    """``(N,)`` fundamental frequency (Hz) of each centred frame by YIN (de Cheveigné and Kawahara 2002):
    the shortest period whose normalised difference is a local minimum under ``threshold`` (step 4),
    else the global minimum, refined by parabolic interpolation (step 5). No voicing decision."""
    min_period = int(np.floor(sr / fmax))
    max_period = min(int(np.ceil(sr / fmin)), frame_length - 1)
    frames = centred_frames(np.asarray(audio, dtype=np.float32), frame_length, hop)
    cmnd = _normalised_difference(frames, min_period, max_period)  # (P, N)
    trough = np.zeros_like(cmnd, dtype=bool)
    trough[1:-1] = (cmnd[1:-1] < cmnd[:-2]) & (cmnd[1:-1] <= cmnd[2:])
    trough[0] = cmnd[0] < cmnd[1]
    deep = trough & (cmnd < threshold)
    best = np.where(deep.any(axis=0), np.argmax(deep, axis=0), np.argmin(cmnd, axis=0))  # (N,)
    shift = np.take_along_axis(_parabolic_shifts(cmnd), best[None], axis=0)[0]
    return sr / (min_period + best + shift)


def onset_strength(log_mel: np.ndarray, n_fft: int, hop: int) -> np.ndarray:
    """``(N,)`` spectral flux of ``log_mel`` ``(M, N)``: the mean over bands of each band's rise from the
    previous frame (falls count 0), delayed by ``1 + n_fft // (2 hop)`` frames so that a rise is
    reported at the frame centred on it."""
    flux = np.maximum(0.0, log_mel[:, 1:] - log_mel[:, :-1]).mean(axis=0)  # (N - 1,)
    delay = 1 + n_fft // (2 * hop)
    return np.concatenate([np.zeros(delay, flux.dtype), flux])[: log_mel.shape[1]]


def _window_max(x: np.ndarray, before: int, after: int) -> np.ndarray:
    """``max(x[n - before : n + after])`` for each ``n``, the window cut at both ends."""
    padded = np.pad(x, (before, after - 1), constant_values=-np.inf)
    return sliding_window_view(padded, before + after).max(axis=1)


def _window_mean(x: np.ndarray, before: int, after: int) -> np.ndarray:
    """``mean(x[n - before : n + after])`` for each ``n``, the window cut at both ends."""
    n = np.arange(len(x))
    low, high = np.maximum(n - before, 0), np.minimum(n + after, len(x))
    sums = np.concatenate([[0.0], np.cumsum(x, dtype=np.float64)])
    return (sums[high] - sums[low]) / (high - low)


def onset_frames(strength: np.ndarray, sr: int, hop: int) -> np.ndarray:
    """Frames of the onsets in an onset-strength envelope, picked as Böck, Krebs and Schedl (2012)
    do: scaled to [0, 1], a frame is an onset where it is the maximum of the 30 ms before it, at least
    0.07 above the mean of the 100 ms around it, and 30 ms after the previous onset."""
    x = strength - strength.min()
    x = x / (x.max() + np.finfo(x.dtype).tiny)
    if not x.any() or not np.isfinite(x).all():
        return np.zeros(0, dtype=int)
    frames_30ms, frames_100ms = int(0.03 * sr // hop), int(0.10 * sr // hop)
    peak = x == _window_max(x, frames_30ms, 1)
    peak &= x >= _window_mean(x, frames_100ms, frames_100ms + 1) + 0.07
    onsets, free_from = [], 0
    for frame in np.flatnonzero(peak):
        if frame >= free_from:
            onsets.append(frame)
            free_from = frame + frames_30ms + 1
    return np.asarray(onsets, dtype=int)
