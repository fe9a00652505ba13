"""Speech-motion synchrony: BeatAlign (audio onsets against minima of joint speed), its BEAT2/EMAGE
variant, and the correlation between joint speed and the audio's onset strength."""

from __future__ import annotations

from collections.abc import Sequence

import librosa
import numpy as np
from scipy.signal import argrelextrema

from ohgesture.metrics.errors import MetricError, finite_array, select_joints

SIGMA = 0.3
"""Width (seconds) of the Gaussian that scores the distance between an audio and a motion beat."""

HOP_LENGTH = 512
"""STFT hop of the onset detector (librosa's default, and BEAT's)."""

BEAT2_UPPER_BODY_13: tuple[str, ...] = (
    "spine1", "spine2", "spine3", "neck", "left_collar", "right_collar", "head",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
)
"""The SMPL-X joints (indices 3, 6, 9, 12-21) whose speeds BEAT2/EMAGE's BeatAlign averages over."""


def audio_beats(audio, sr: int, backtrack: bool = True, hop_length: int = HOP_LENGTH) -> np.ndarray:
    """Onset times (seconds) of mono ``audio`` sampled at ``sr`` Hz, (K,).

    librosa's onset detector on the log-mel onset-strength envelope; with ``backtrack`` each onset is
    moved back to the preceding minimum of the frame RMS energy, as BEAT does. Times are converted at
    the true ``sr``: BEAT's code converts onset frames with librosa's default 22050 Hz although its
    audio is 16 kHz, so its audio beats are at 16000 / 22050 = 0.726 of their true times (an onset at
    10 s is scored as one at 7.26 s). BEAT2/EMAGE's variant (:func:`beat_align_beat2`) uses the onsets
    without backtracking, at the true rate: ``backtrack=False``.
    """
    y = _audio(audio, sr)
    magnitude = np.abs(librosa.stft(y, hop_length=hop_length))  # (F, frames)
    strength = _onset_strength(magnitude, sr)
    energy = librosa.feature.rms(S=magnitude)[0]
    return librosa.onset.onset_detect(onset_envelope=strength, sr=sr, hop_length=hop_length,
                                      backtrack=backtrack, energy=energy, units="time")


def onset_envelope(audio, sr: int, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Onset strength of ``audio`` at (close to) ``fps`` frames per second: times (K,), strength (K,).

    The hop is one motion frame of samples (``round(sr / fps)``), so the envelope needs no resampling
    to be compared with motion at ``fps``.
    """
    y = _audio(audio, sr)
    hop = max(1, round(sr / fps))
    magnitude = np.abs(librosa.stft(y, hop_length=hop))
    strength = _onset_strength(magnitude, sr)
    return librosa.times_like(strength, sr=sr, hop_length=hop), strength


def _audio(audio, sr: int) -> np.ndarray:
    if sr <= 0:
        raise MetricError(f"the sample rate must be positive, not {sr}")
    y = finite_array("audio", audio, ndim=1)
    if len(y) == 0:
        raise MetricError("the audio is empty")
    return y.astype(np.float32)


def _onset_strength(magnitude: np.ndarray, sr: int) -> np.ndarray:
    """librosa's spectral-flux onset strength of a magnitude spectrogram, on its log-power mel bands."""
    mel = librosa.feature.melspectrogram(S=magnitude**2, sr=sr)
    return librosa.onset.onset_strength(S=librosa.power_to_db(mel), sr=sr)


def joint_speeds(positions, fps: float) -> np.ndarray:
    """Speed of each joint (units per second), (T, J), from positions (T, J, 3).

    Central differences (one-sided at the ends), so a speed minimum is dated at the frame where it
    happens. BEAT takes forward differences ``x[t+1] - x[t]`` dated at ``t``, which puts its motion beats
    half a frame (33 ms at 15 fps) early.
    """
    array = finite_array("positions", positions, ndim=3)
    if len(array) < 2:
        raise MetricError(f"speeds need at least 2 frames, not {len(array)}")
    if fps <= 0:
        raise MetricError(f"fps must be positive, not {fps}")
    return np.linalg.norm(np.gradient(array, 1.0 / fps, axis=0), axis=-1)


def mean_speed(positions, fps: float, joints: Sequence[int] | None = None) -> np.ndarray:
    """Mean speed over ``joints`` (all joints when None), (T,)."""
    speeds = joint_speeds(positions, fps)
    return speeds[:, select_joints(joints, speeds.shape[1])].mean(axis=1)


def motion_beats(positions, fps: float, joints: Sequence[int] | None = None, order: int = 2) -> np.ndarray:
    """Motion beats (seconds): local minima of the mean speed of ``joints``, (K,).

    A frame is a beat when its speed is strictly below that of the ``order`` frames on each side
    (``scipy.signal.argrelextrema``, as BEAT), so a figure that stands still has no beats. BEAT scores
    one joint, meant to be the right wrist, by the speed of its Euler angles; but its "wrist" slice is
    entries 36-38 of the 141-d vector, joint 12, ``RHandR2``: a ring-finger joint. Here the
    speeds are those of the given array (joint positions, or Euler angles (T, J, 3) to follow BEAT), and
    ``joints`` selects the joints by index, averaged; all joints when None.
    """
    if order < 1:
        raise MetricError(f"the minimum order must be at least 1, not {order}")
    speed = mean_speed(positions, fps, joints)
    return argrelextrema(speed, np.less, order=order)[0] / fps


def beat_align(audio_beats, motion_beats, sigma: float = SIGMA) -> float:
    """BeatAlign: ``1/|B_a| * sum_{a in B_a} exp(-min_{m in B_m} (a - m)^2 / (2 sigma^2))``.

    The mean over audio beats of a Gaussian of the distance to the nearest motion beat: BEAT's code
    (and EMAGE's). The EMoG paper's Eq. 13 writes it the other way round, as a mean over motion beats
    of the distance to the nearest audio beat, which rewards a motion that moves rarely but on onsets;
    the published numbers come from the code, so the code's direction is kept. No motion beats scores
    0; no audio beats is an error (the mean is undefined).
    """
    audio = finite_array("audio beats", audio_beats, ndim=1)
    motion = np.sort(finite_array("motion beats", motion_beats, ndim=1))
    if sigma <= 0:
        raise MetricError(f"sigma must be positive, not {sigma}")
    if len(audio) == 0:
        raise MetricError("there are no audio beats; BeatAlign averages over them")
    if len(motion) == 0:
        return 0.0
    distance = _nearest_distance(audio, motion)
    return float(np.mean(np.exp(-(distance**2) / (2.0 * sigma**2))))


def _nearest_distance(points: np.ndarray, sorted_targets: np.ndarray) -> np.ndarray:
    """Distance from each point to the nearest of the sorted targets, (K,)."""
    right = np.clip(np.searchsorted(sorted_targets, points), 0, len(sorted_targets) - 1)
    left = np.clip(right - 1, 0, len(sorted_targets) - 1)
    return np.minimum(np.abs(points - sorted_targets[left]), np.abs(points - sorted_targets[right]))


def beat_align_beat2(audio_beats, positions, fps: float, joints: Sequence[int] | None = None, *,
                     speed_scale=None, order: int = 7, threshold: float = 0.3, margin: float = 2.0,
                     sigma: float = SIGMA) -> float:
    """BeatAlign as BEAT2/EMAGE compute it: per joint, then averaged over ``joints``.

    Each joint's speed is divided by ``speed_scale`` (its mean speed over the training data, (J,) or
    (K,) for the chosen joints; this sequence's own mean speed when None); its beats are the minima of
    ``order`` 7 whose normalised speed exceeds ``threshold`` (pauses are not beats); the first and last
    ``margin`` seconds are ignored for both motion and audio beats. A joint without beats scores 0, as
    in EMAGE. Give the audio beats of ``audio_beats(..., backtrack=False)`` and, on SMPL-X, the joints
    of :data:`BEAT2_UPPER_BODY_13`. EMAGE tests the threshold at the frame number counted from the
    sequence start although its minima are counted from the margin, i.e. 2 s away from the minimum;
    here each minimum is tested at its own frame.
    """
    speeds = joint_speeds(positions, fps)
    speeds = speeds[:, select_joints(joints, speeds.shape[1])]  # (T, K)
    scale = _speed_scale(speed_scale, speeds, joints)
    normalised = speeds / scale
    start = round(margin * fps)
    stop = len(speeds) - start
    if stop - start <= 2 * order:
        raise MetricError(f"{len(speeds)} frames at {fps} fps leave too little motion inside "
                          f"{margin} s margins for minima of order {order}")
    audio = finite_array("audio beats", audio_beats, ndim=1)
    audio = audio[(audio >= start / fps) & (audio < stop / fps)]
    scores = []
    for column in normalised[start:stop].T:
        minima = argrelextrema(column, np.less, order=order)[0]
        minima = minima[column[minima] > threshold]
        scores.append(beat_align(audio, (minima + start) / fps, sigma))
    return float(np.mean(scores))


def _speed_scale(speed_scale, speeds: np.ndarray, joints: Sequence[int] | None) -> np.ndarray:
    if speed_scale is None:
        scale = speeds.mean(axis=0)
    else:
        scale = finite_array("speed scale", speed_scale, ndim=1)
        if joints is not None and len(scale) != speeds.shape[1]:
            scale = scale[select_joints(joints, len(scale))]
        if len(scale) != speeds.shape[1]:
            raise MetricError(f"the speed scale has {len(scale)} entries for {speeds.shape[1]} joints")
    return np.where(scale > 0, scale, 1.0)


def speed_onset_correlation(positions, fps: float, audio, sr: int,
                            joints: Sequence[int] | None = None) -> float:
    """Pearson correlation between the mean joint speed and the audio's onset strength, per frame.

    Not a BEAT metric: a synchrony measure that tells a motion's own speech from other speech where
    BeatAlign hardly does (on the ZEGGS take, BeatAlign scores 0.90 against its own audio and 0.89
    against unrelated speech, because a speed minimum comes every third of a second). Computed over
    the frames that both the motion and the audio cover.
    """
    speed = mean_speed(positions, fps, joints)  # (T,)
    times, strength = onset_envelope(audio, sr, fps)
    frame_times = np.arange(len(speed)) / fps
    covered = frame_times <= times[-1]
    strength_at = np.interp(frame_times[covered], times, strength)
    speed = speed[covered]
    if len(speed) < 2 or speed.std() == 0 or strength_at.std() == 0:
        raise MetricError("speed or onset strength is constant over the shared frames; no correlation")
    return float(np.corrcoef(speed, strength_at)[0, 1])
