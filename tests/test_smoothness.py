"""Smoothness metrics on motion whose derivatives are known in closed form: a cubic, a circle, a still
joint, and the real ZEGGS take resampled."""

from __future__ import annotations

import numpy as np
import pytest

from ohgesture import read_bvh
from ohgesture.metrics import (
    MetricError,
    acceleration_per_joint,
    jerk_per_joint,
    joint_derivative,
    mean_acceleration,
    mean_jerk,
    smoothness_ratio,
)
from ohgesture.metrics.plots import plot_speed_and_onsets
from ohgesture.motion.resample import resample


def cubic(a: float, frames: int, fps: float) -> np.ndarray:
    """One joint at x = a t^3: positions (T, 1, 3)."""
    t = np.arange(frames) / fps
    positions = np.zeros((frames, 1, 3))
    positions[:, 0, 0] = a * t**3
    return positions


def circle(radius: float, omega: float, frames: int, fps: float) -> np.ndarray:
    """One joint on a circle of ``radius`` at ``omega`` rad/s in the x-y plane: positions (T, 1, 3)."""
    t = np.arange(frames) / fps
    return np.stack([radius * np.cos(omega * t), radius * np.sin(omega * t), np.zeros_like(t)], -1)[:, None]


def test_cubic_has_acceleration_6at_at_the_middle_frame_and_constant_jerk_6a():
    # diff^2 of a t^3 at step h is a h^3 ((k+2)^3 - 2 (k+1)^3 + k^3) = 6 a h^3 (k + 1): 6 a t at frame k+1
    a, fps, frames = 2.0, 20.0, 41
    acceleration = joint_derivative(cubic(a, frames, fps), fps, 2)[:, 0]
    assert acceleration == pytest.approx(6 * a * np.arange(1, frames - 1) / fps)
    # the mean of t over frames 1..39 (0.05 s to 1.95 s) is 1 s
    assert mean_acceleration(cubic(a, frames, fps), fps) == pytest.approx(6 * a * 1.0)
    # diff^3 of a t^3 is 6 a h^3 exactly: jerk 6 a at every frame
    assert jerk_per_joint(cubic(a, frames, fps), fps) == pytest.approx([6 * a])


def test_circle_has_the_discrete_centripetal_acceleration_and_jerk():
    # diff^n of R e^{i w t} is R e^{i w t} (e^{i w h} - 1)^n, of magnitude R (2 sin(w h / 2))^n
    radius, omega, fps = 10.0, 2 * np.pi * 1.5, 30.0
    positions = circle(radius, omega, 300, fps)
    chord = 2 * np.sin(omega / fps / 2)
    assert mean_acceleration(positions, fps) == pytest.approx(radius * chord**2 * fps**2)
    assert mean_jerk(positions, fps) == pytest.approx(radius * chord**3 * fps**3)
    # and they approach the continuous R w^2 and R w^3 (within 2 % at 30 fps for 1.5 Hz)
    assert mean_acceleration(positions, fps) == pytest.approx(radius * omega**2, rel=0.02)
    assert mean_jerk(positions, fps) == pytest.approx(radius * omega**3, rel=0.03)


def test_per_joint_values_and_the_overall_mean_over_joints():
    fps = 20.0
    moving = circle(5.0, 3.0, 100, fps)
    still = np.full_like(moving, 7.0)
    positions = np.concatenate([moving, still], axis=1)  # (T, 2, 3)
    per_joint = acceleration_per_joint(positions, fps)
    assert per_joint[1] == 0.0 and per_joint[0] == pytest.approx(mean_acceleration(moving, fps))
    assert mean_acceleration(positions, fps) == pytest.approx(per_joint.mean())
    assert mean_acceleration(positions, fps, joints=[1]) == 0.0
    assert mean_jerk(positions, fps, joints=[0]) == pytest.approx(mean_jerk(moving, fps))


def test_values_are_per_second_so_the_frame_rate_does_not_change_them():
    radius, omega = 10.0, 2.0
    at_20 = mean_acceleration(circle(radius, omega, 200, 20.0), 20.0)
    at_60 = mean_acceleration(circle(radius, omega, 600, 60.0), 60.0)
    assert at_20 == pytest.approx(at_60, rel=0.01) and at_20 == pytest.approx(radius * omega**2, rel=0.01)


def test_jitter_raises_acceleration_far_more_than_speed():
    fps = 20.0
    smooth = circle(10.0, 2.0, 200, fps)
    jitter = smooth + 0.5 * np.random.default_rng(0).standard_normal(smooth.shape)
    ratio = smoothness_ratio(mean_acceleration(jitter, fps), mean_acceleration(smooth, fps))
    speed_ratio = mean_jerk(jitter, fps) / mean_jerk(smooth, fps)
    assert ratio > 5 and speed_ratio > ratio


def test_real_zeggs_take_scores_depend_on_the_stated_frame_rate(data_dir):
    motion = read_bvh(data_dir / "zeggs" / "067_Speech_2_x_1_0_30fps.bvh")
    at_30 = mean_acceleration(motion.global_positions(), 30.0)
    at_20 = mean_acceleration(resample(motion, 20.0).global_positions(), 20.0)
    # hundreds of cm/s^2; the antialiased 20 fps take has lost the 10-15 Hz tremor of the capture, so
    # its acceleration is about a third lower: scores only compare at one frame rate
    assert 300 < at_20 < 0.8 * at_30 < 1000
    jerk_30 = mean_jerk(motion.global_positions(), 30.0)
    assert jerk_30 > at_30 * 10  # jerk weighs the tremor yet more (per second, one more factor of ~fps)


def test_speed_and_onset_curves_are_one_png(tmp_path):
    from matplotlib.image import imread

    fps, sr = 20.0, 16000
    audio = np.random.default_rng(0).standard_normal(3 * sr).astype(np.float32) * 0.1
    path = plot_speed_and_onsets({"true": circle(5.0, 2.0, 60, fps), "generated": circle(5.0, 3.0, 60, fps)},
                                 fps, audio, sr, tmp_path / "curves.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and imread(path).ndim == 3
    assert [p.name for p in tmp_path.iterdir()] == ["curves.png"]
    with pytest.raises(MetricError, match="no motion"):
        plot_speed_and_onsets({}, fps, audio, sr, tmp_path / "none.png")


def test_bad_input_is_one_clear_error():
    with pytest.raises(MetricError, match="at least 4 frames"):
        mean_jerk(np.zeros((3, 2, 3)), 20.0)
    with pytest.raises(MetricError, match="fps must be positive"):
        mean_acceleration(np.zeros((5, 2, 3)), 0.0)
    with pytest.raises(MetricError, match="NaN"):
        mean_acceleration(np.full((5, 2, 3), np.nan), 20.0)
    with pytest.raises(MetricError, match="do not select"):
        mean_acceleration(np.zeros((5, 2, 3)), 20.0, joints=[4])
    with pytest.raises(MetricError, match="must be positive"):
        smoothness_ratio(3.0, 0.0)
