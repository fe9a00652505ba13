"""Speech audio: loading any file to mono float32, and acoustic features at the motion frame rate.

Loading goes through libsndfile (``soundfile``: WAV of any width, FLAC, OGG, MP3) and soxr resampling.
Acoustic features follow DiffuseStyleGesture+ (GENEA 2023): log-mel, MFCC, prosody (energy, delta
energy, pitch, delta pitch) and onsets (the analyses are :mod:`ohgesture.features.spectral`),
computed on a 100 Hz analysis grid and then taken at the motion frames: frame ``k`` is centred at time
``k / fps``, and there are exactly as many frames as the motion has.
"""

from __future__ import annotations

import functools
import os
import struct
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import soundfile as sf
import soxr

from ohgesture.errors import AudioError, ConfigError
from ohgesture.features import spectral
from ohgesture.features.cache import FeatureCache

SAMPLE_RATE = 16000
TARGET_RMS_DBFS = -20.0
MAX_PEAK_DBFS = -1.0
MIN_SECONDS = 0.1
"""Shorter audio holds no syllable to gesture to, and is shorter than one analysis frame (64 ms)."""
# Streaming writers leave the RIFF data size at 0 or all ones: the length is then "until end of file".
_UNKNOWN_DATA_SIZES = (0, 0xFFFFFFFF)


def _wav_data_shortfall(path: Path) -> tuple[int, int] | None:
    """``(declared, present)`` byte counts of a RIFF/WAVE ``data`` chunk that is shorter than declared.

    Written by hand because libsndfile reads such a file without complaint and returns only the samples
    that are there, which would silently shorten the speech and the motion made from it.
    """
    size = path.stat().st_size
    with path.open("rb") as f:
        head = f.read(12)
        if len(head) < 12 or head[:4] != b"RIFF" or head[8:12] != b"WAVE":
            return None
        while len(chunk := f.read(8)) == 8:
            chunk_id, chunk_size = chunk[:4], struct.unpack("<I", chunk[4:])[0]
            if chunk_id == b"data":
                present = size - f.tell()
                short = chunk_size not in _UNKNOWN_DATA_SIZES and chunk_size > present
                return (chunk_size, present) if short else None
            f.seek(chunk_size + (chunk_size & 1), os.SEEK_CUR)  # chunks are padded to even sizes
    return None


def _checked_info(path: str | Path) -> Any:
    """``soundfile.info`` of a file that exists, is audio, holds samples and is not truncated."""
    path = Path(path)
    if not path.exists():
        raise AudioError(path, "file not found")
    if path.is_dir():
        raise AudioError(path, "is a directory, not an audio file")
    try:
        info = sf.info(str(path))
    except sf.LibsndfileError as error:
        raise AudioError(path, f"not a readable audio file ({error.error_string})") from error
    shortfall = _wav_data_shortfall(path)
    if shortfall is not None:
        declared, present = shortfall
        raise AudioError(
            path, f"truncated: the header declares {declared} bytes of samples, there are {present}"
        )
    if info.frames <= 0:
        raise AudioError(path, "contains no audio samples")
    return info


def audio_summary(path: str | Path) -> dict[str, Any]:
    """What ``ohgesture info`` shows for an audio file: format, subtype, rate, channels, length."""
    info = _checked_info(path)
    return {
        "format": info.format,
        "subtype": info.subtype,
        "sample_rate": info.samplerate,
        "channels": info.channels,
        "frames": info.frames,
        "duration": info.frames / info.samplerate,
    }


def normalize_loudness(
    audio: np.ndarray, target_rms_dbfs: float = TARGET_RMS_DBFS, max_peak_dbfs: float = MAX_PEAK_DBFS
) -> np.ndarray:
    """Scale to an RMS of ``target_rms_dbfs`` (over the whole clip), unless that would push the peak
    above ``max_peak_dbfs``, in which case the peak sets the gain. All-silent audio is returned as is."""
    peak = float(np.max(np.abs(audio)))
    if peak == 0.0:
        return audio
    rms = float(np.sqrt(np.mean(np.square(audio, dtype=np.float64))))
    gain = min(10 ** (target_rms_dbfs / 20) / rms, 10 ** (max_peak_dbfs / 20) / peak)
    return (audio * gain).astype(np.float32)


def load_audio(path: str | Path, sr: int = SAMPLE_RATE, normalize: bool = False) -> np.ndarray:
    """Read an audio file as mono float32 at ``sr`` Hz, shape ``(N,)``.

    Channels are averaged; other rates are resampled with soxr (high quality). With ``normalize`` the
    loudness is set by :func:`normalize_loudness` (-20 dBFS RMS, peak at most -1 dBFS).
    Raises :class:`AudioError` for a missing, non-audio, empty, truncated or too short file, and for
    one with NaN or infinite samples (float WAV can hold them; every feature would be NaN).
    """
    info = _checked_info(path)
    try:
        samples, rate = sf.read(str(path), dtype="float32", always_2d=True)  # (N, channels)
    except sf.LibsndfileError as error:
        raise AudioError(path, f"cannot decode ({error.error_string})") from error
    if len(samples) < info.frames:
        raise AudioError(path, f"truncated: the header declares {info.frames} frames, {len(samples)} decode")
    if not np.isfinite(samples).all():
        bad = int(np.flatnonzero(~np.isfinite(samples).all(axis=1))[0])
        raise AudioError(path, f"sample {bad} (at {bad / rate:.3f} s) is NaN or infinite")
    if len(samples) < MIN_SECONDS * rate:
        raise AudioError(path, f"lasts {len(samples) / rate:.4f} s ({len(samples)} samples): "
                               f"speech needs at least {MIN_SECONDS:g} s")
    mono = samples.mean(axis=1)  # (N,)
    if rate != sr:
        mono = soxr.resample(mono, rate, sr, quality="HQ")
    mono = np.ascontiguousarray(mono, dtype=np.float32)
    return normalize_loudness(mono) if normalize else mono


def motion_frame_count(num_samples: int, fps: float, sr: int = SAMPLE_RATE) -> int:
    """Frames of motion as long as the audio: ``round(duration * fps)``."""
    return round(num_samples / sr * fps)


def interpolate_frames(values: np.ndarray, rate_hz: float, fps: float, num_frames: int) -> np.ndarray:
    """Linearly interpolate frames taken at times ``i / rate_hz`` to the times ``k / fps``.

    ``values`` is ``(N, D)``; the result ``(num_frames, D)`` float32. Times past either end hold the
    end frame's value (a motion slightly longer than its audio keeps the last features).
    """
    if len(values) == 0:
        raise ValueError("cannot interpolate an empty feature sequence")
    position = np.clip(np.arange(num_frames) * (rate_hz / fps), 0, len(values) - 1)  # (T,)
    lower = np.floor(position).astype(int)
    upper = np.minimum(lower + 1, len(values) - 1)
    weight = (position - lower)[:, None]  # (T, 1)
    return ((1 - weight) * values[lower] + weight * values[upper]).astype(np.float32)


@dataclass(frozen=True)
class AcousticSettings:
    """Which acoustic features to compute, and how; a group with size 0 is left out.

    Columns come in the order mel, mfcc, prosody, onset; :meth:`columns` gives each group's slice.
    Analysis frames are ``n_fft`` samples (64 ms at 16 kHz) every ``hop_length`` samples (10 ms).
    """

    sample_rate: int = SAMPLE_RATE
    n_mels: int = 64
    n_mfcc: int = 40
    prosody: bool = True
    onsets: bool = True
    n_fft: int = 1024
    hop_length: int = 160
    pitch_min_hz: float = 65.0
    pitch_max_hz: float = 500.0
    voicing_range_db: float = 35.0
    silence_dbfs: float = -70.0

    def __post_init__(self) -> None:
        if self.n_mfcc > self.mel_bands:
            raise ConfigError(f"n_mfcc ({self.n_mfcc}) cannot exceed the mel bands ({self.mel_bands})")

    @property
    def mel_bands(self) -> int:
        """Bands of the log-mel that MFCC and onsets are computed from (64 when the mel group is off)."""
        return self.n_mels or 64

    @property
    def groups(self) -> dict[str, int]:
        """Group name -> number of columns, in column order."""
        return {
            "mel": self.n_mels,
            "mfcc": self.n_mfcc,
            "prosody": 4 if self.prosody else 0,
            "onset": 2 if self.onsets else 0,
        }

    @property
    def dim(self) -> int:
        return sum(self.groups.values())

    @property
    def analysis_rate_hz(self) -> float:
        return self.sample_rate / self.hop_length

    def columns(self, group: str) -> slice:
        """The columns of ``group`` ("mel", "mfcc", "prosody": energy, d-energy, pitch, d-pitch;
        "onset": strength, flag)."""
        start = 0
        for name, size in self.groups.items():
            if name == group:
                return slice(start, start + size)
            start += size
        raise KeyError(f"unknown feature group {group!r}; groups are {list(self.groups)}")

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _delta(values: np.ndarray, fps: float) -> np.ndarray:
    """Rate of change per second (central differences), so its scale does not depend on the fps."""
    return np.gradient(values) * fps if len(values) > 1 else np.zeros_like(values)


def _prosody(
    audio: np.ndarray, rms_db: np.ndarray, fps: float, num_frames: int, settings: AcousticSettings
) -> np.ndarray:
    """``(T, 4)``: energy (dBFS), its delta (dB/s), pitch (Hz, 0 when unvoiced), its delta (Hz/s).

    Pitch is YIN (de Cheveigné and Kawahara 2002; :func:`spectral.yin`), about 50x faster than pYIN on a
    minute of speech. YIN has no voicing decision, so frames within ``voicing_range_db`` of the loudest
    frame and above ``silence_dbfs`` count as voiced. Pitch is taken at the nearest analysis frame so
    that 0 keeps meaning unvoiced; its delta is 0 where a frame or a neighbour is unvoiced.
    """
    f0 = spectral.yin(audio, settings.pitch_min_hz, settings.pitch_max_hz, settings.sample_rate,
                      settings.n_fft, settings.hop_length)[: len(rms_db)]
    voiced = rms_db > max(rms_db.max() - settings.voicing_range_db, settings.silence_dbfs)
    pitch_fine = np.where(voiced, f0, 0.0)
    rate = settings.analysis_rate_hz
    nearest = np.minimum(np.round(np.arange(num_frames) * rate / fps).astype(int), len(pitch_fine) - 1)
    pitch = pitch_fine[nearest]  # (T,)
    energy = interpolate_frames(rms_db[:, None], rate, fps, num_frames)[:, 0]  # (T,)
    voiced_frame = np.pad(pitch > 0, 1, mode="edge")
    steady = voiced_frame[:-2] & voiced_frame[1:-1] & voiced_frame[2:]  # the frame and both neighbours
    return np.stack([energy, _delta(energy, fps), pitch, np.where(steady, _delta(pitch, fps), 0.0)], axis=1)


def _onsets(log_mel: np.ndarray, fps: float, num_frames: int, settings: AcousticSettings) -> np.ndarray:
    """``(T, 2)``: onset strength (spectral flux of the log-mel), max-pooled over each motion frame so
    that narrow peaks survive, and a 1/0 flag on the frame nearest each detected onset."""
    sr, hop = settings.sample_rate, settings.hop_length
    envelope = spectral.onset_strength(log_mel, settings.n_fft, hop)  # (N,)
    owner = np.round(np.arange(len(envelope)) * fps / settings.analysis_rate_hz).astype(int)
    inside = owner < num_frames
    strength = np.zeros(num_frames)
    np.maximum.at(strength, owner[inside], envelope[inside])
    onset_times = spectral.onset_frames(envelope, sr, hop) * hop / sr
    onset_frames = np.round(onset_times * fps).astype(int)
    flags = np.zeros(num_frames)
    flags[onset_frames[onset_frames < num_frames]] = 1.0
    return np.stack([strength, flags], axis=1)


@functools.lru_cache(maxsize=4)
def _mel_filterbank(sr: int, n_fft: int, n_mels: int) -> np.ndarray:
    """The filterbank of :func:`spectral.mel_filterbank`, made once per setting (every window uses it)."""
    return spectral.mel_filterbank(sr, n_fft, n_mels)


def _compute_acoustic(
    audio: np.ndarray, fps: float, num_frames: int, settings: AcousticSettings
) -> np.ndarray:
    sr, rate = settings.sample_rate, settings.analysis_rate_hz
    power = spectral.stft_power(audio, settings.n_fft, settings.hop_length)  # (F, N)
    mel_power = _mel_filterbank(sr, settings.n_fft, settings.mel_bands) @ power  # (M, N)
    # Absolute dB (not relative to the clip's maximum), so levels compare across clips.
    log_mel = spectral.power_to_db(mel_power, amin=1e-10)  # (M, N)
    groups = []
    if settings.n_mels:
        groups.append(interpolate_frames(log_mel.T, rate, fps, num_frames))
    if settings.n_mfcc:
        mfcc = spectral.mfcc(log_mel, settings.n_mfcc)  # (n_mfcc, N)
        groups.append(interpolate_frames(mfcc.T, rate, fps, num_frames))
    if settings.prosody:
        # From the samples, not the Hann-windowed STFT, which would read 4.3 dB low.
        rms = spectral.frame_rms(audio, settings.n_fft, settings.hop_length)  # (N,)
        rms_db = spectral.power_to_db(rms**2, amin=1e-10)
        groups.append(_prosody(audio, rms_db, fps, num_frames, settings))
    if settings.onsets:
        groups.append(_onsets(log_mel, fps, num_frames, settings))
    return np.concatenate([np.zeros((num_frames, 0)), *groups], axis=1).astype(np.float32)


# Audio is analysed in short windows on a fixed grid from its first sample, each with context, so that
# a live stream computes exactly the rows a whole file gets (ohgesture.features.incremental) and the
# model is trained on the features it is streamed, while memory stays flat in the audio's length.
WINDOW_SECONDS = 2.0
LEFT_CONTEXT_SECONDS = 2.0  # the pitch's voicing gate compares a frame with the loudest of the stretch
RIGHT_CONTEXT_SECONDS = 0.5  # beyond the reach of the STFT, YIN and onset frames (64 ms) and the deltas


@dataclass(frozen=True)
class Stretch:
    """The audio one window's rows are computed from: frames ``[begin, end)`` around ``[first, last)``,
    samples ``[sample_start, sample_stop)``."""

    first: int
    last: int
    begin: int
    end: int
    sample_start: int
    sample_stop: int


def window_stretch(
    first: int, num_frames: int, num_samples: int, fps: float, sr: int = SAMPLE_RATE
) -> Stretch:
    """The stretch of the window starting at frame ``first`` of ``num_frames`` (``num_samples`` samples).

    Frame ``k`` is centred on sample ``round(k / fps * sr)``; the window has ``WINDOW_SECONDS`` of
    frames (fewer at the end) and ``LEFT_CONTEXT_SECONDS`` / ``RIGHT_CONTEXT_SECONDS`` of context.
    """
    last = min(first + round(WINDOW_SECONDS * fps), num_frames)
    begin = max(first - round(LEFT_CONTEXT_SECONDS * fps), 0)
    end = min(last + round(RIGHT_CONTEXT_SECONDS * fps), num_frames)
    return Stretch(first, last, begin, end, round(begin / fps * sr), min(round(end / fps * sr), num_samples))


def stretch_rows(samples: np.ndarray, stretch: Stretch, fps: float, settings: AcousticSettings) -> np.ndarray:
    """The window's rows ``[first, last)`` from the stretch's ``samples``."""
    rows = _compute_acoustic(samples, fps, stretch.end - stretch.begin, settings)
    return rows[stretch.first - stretch.begin : stretch.last - stretch.begin]


def _in_windows(audio: np.ndarray, fps: float, num_frames: int, settings: AcousticSettings) -> np.ndarray:
    """:func:`_compute_acoustic` over the windows of :func:`window_stretch`, stitched by frame.

    Frames inside a window do not depend on where the window ends, except through the pitch's voicing
    gate (relative to the loudest frame of the stretch) and the onset picking (relative to the
    stretch's strongest onset).
    """
    parts = []
    for first in range(0, num_frames, round(WINDOW_SECONDS * fps)):
        stretch = window_stretch(first, num_frames, len(audio), fps, settings.sample_rate)
        parts.append(stretch_rows(audio[stretch.sample_start : stretch.sample_stop], stretch, fps, settings))
    return np.concatenate(parts)


def acoustic_features(
    audio: np.ndarray,
    fps: float,
    num_frames: int | None = None,
    settings: AcousticSettings | None = None,
    cache: FeatureCache | None = None,
) -> np.ndarray:
    """Acoustic features of mono ``audio`` at ``settings.sample_rate``, one row per motion frame.

    Returns ``(num_frames, settings.dim)`` float32; ``num_frames`` defaults to ``round(duration * fps)``.
    Row ``k`` describes the audio around time ``k / fps``. The audio is analysed in windows of 2 s with
    2 s of context before and 0.5 s after (:func:`window_stretch`), as a live stream computes them
    (memory stays flat in the audio's length). With a ``cache`` the result is stored under the hash of
    the samples and settings, and a repeated call loads it.
    """
    settings = settings or AcousticSettings()
    if fps <= 0:
        raise ValueError(f"fps must be positive, got {fps}")
    if audio.ndim != 1 or len(audio) == 0:
        raise ValueError(f"audio must be a non-empty 1-D array, got shape {audio.shape}")
    audio = np.ascontiguousarray(audio, dtype=np.float32)
    if num_frames is None:
        num_frames = motion_frame_count(len(audio), fps, settings.sample_rate)

    def compute() -> np.ndarray:
        return _in_windows(audio, fps, num_frames, settings)

    if cache is None:
        return compute()
    windows = (WINDOW_SECONDS, LEFT_CONTEXT_SECONDS, RIGHT_CONTEXT_SECONDS)
    key_settings = {"features": "acoustic", "fps": fps, "num_frames": num_frames, "windows": windows,
                    **settings.as_dict()}
    return cache.fetch(key_settings, audio, compute=compute)

