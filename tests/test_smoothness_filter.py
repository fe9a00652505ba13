"""The zero-phase rotation low-pass: it removes jitter above the cut-off, does not delay the motion, keeps
a slerp on its great circle, and is reached from the pipeline and `generate --smooth`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import soundfile
from scipy.spatial.transform import Rotation

from ohgesture.cli import main
from ohgesture.config import load_config
from ohgesture.data.preprocess import PreprocessSettings, preprocess
from ohgesture.data.synthetic import synthesize_take, write_corpus
from ohgesture.errors import OhgestureError
from ohgesture.metrics import mean_acceleration
from ohgesture.motion import Motion, Skeleton, read_bvh
from ohgesture.motion.smoothing import smooth_rotations
from ohgesture.train import Trainer
from ohgesture.training_config import TrainConfig

CONFIGS = Path(__file__).resolve().parents[1] / "configs"

FPS = 20.0


def two_joints() -> Skeleton:
    return Skeleton(["root", "hand"], np.array([-1, 0]), np.array([[0.0, 0, 0], [0.0, 30, 0]]))


def motion_of(rotvecs: np.ndarray, roots: np.ndarray | None = None) -> Motion:
    """Both joints rotated by the rotation vectors (T, 3) (radians)."""
    quats = Rotation.from_rotvec(rotvecs).as_quat(scalar_first=True)  # (T, 4)
    roots = np.zeros((len(rotvecs), 3)) if roots is None else roots
    return Motion(two_joints(), np.stack([quats, quats], axis=1), roots, FPS)


def swing(seconds: float, hz: float, jitter: float = 0.0) -> np.ndarray:
    """Rotation vectors about z: a 0.6 rad swing at ``hz`` plus ``jitter`` rad of alternating noise."""
    t = np.arange(round(seconds * FPS)) / FPS
    angle = 0.6 * np.sin(2 * np.pi * hz * t) + jitter * np.where(np.arange(len(t)) % 2, 1.0, -1.0)
    return np.stack([np.zeros_like(t), np.zeros_like(t), angle], axis=-1)


def angles_about_z(motion: Motion) -> np.ndarray:
    return Rotation.from_quat(motion.rotations[:, 1], scalar_first=True).as_rotvec()[:, 2]


def test_jitter_at_the_nyquist_rate_goes_and_the_slow_swing_stays_in_time():
    clean = motion_of(swing(6.0, 0.8))
    noisy = motion_of(swing(6.0, 0.8, jitter=0.05))
    smoothed = smooth_rotations(noisy, 3.0)
    assert smoothed.num_frames == noisy.num_frames
    error = np.abs(angles_about_z(smoothed) - angles_about_z(clean))[10:-10]  # away from the ends
    assert error.max() < 0.02  # of a 0.6 rad swing; the 0.05 rad jitter is gone
    # zero phase: the 0.8 Hz swing is neither delayed nor advanced (a one-way filter would lag it)
    lags = range(-3, 4)
    match = [np.dot(np.roll(angles_about_z(smoothed), lag), angles_about_z(clean)) for lag in lags]
    assert lags[int(np.argmax(match))] == 0
    positions = lambda m: m.global_positions()  # noqa: E731
    assert mean_acceleration(positions(smoothed), FPS) < 1.1 * mean_acceleration(positions(clean), FPS)


def test_a_slerp_stays_on_its_great_circle():
    start = Rotation.from_euler("ZYX", [10, 40, -30], degrees=True)
    end = Rotation.from_euler("ZYX", [80, -20, 50], degrees=True)
    arc = (start.inv() * end).as_rotvec()
    weights = 0.5 - 0.5 * np.cos(np.linspace(0, 3 * np.pi, 90))  # back and forth along the arc
    wobble = 0.03 * np.random.default_rng(0).standard_normal(90)
    rotations = start * Rotation.from_rotvec((weights + wobble)[:, None] * arc)
    motion = motion_of(rotations.as_rotvec())
    smoothed = smooth_rotations(motion, 2.0)
    relative = (start.inv() * Rotation.from_quat(smoothed.rotations[:, 1], scalar_first=True)).as_rotvec()
    off_arc = np.linalg.norm(np.cross(relative, arc / np.linalg.norm(arc)), axis=-1)
    assert off_arc.max() < 1e-9  # every frame is a rotation start * exp(w arc): on the geodesic
    assert np.allclose(np.linalg.norm(smoothed.rotations, axis=-1), 1.0)


def test_still_motion_and_the_root_path():
    roots = np.stack([np.linspace(0, 10, 60), np.zeros(60), np.zeros(60)], axis=-1)
    still = motion_of(np.tile([0.1, 0.2, 0.3], (60, 1)), roots)
    smoothed = smooth_rotations(still, 4.0)
    assert np.allclose(np.abs(np.sum(smoothed.rotations * still.rotations, axis=-1)), 1.0)
    # a straight line at constant speed passes through (odd extension at the ends)
    assert np.allclose(smoothed.root_positions, roots, atol=1e-4)


def test_the_cut_off_must_lie_below_half_the_frame_rate():
    motion = motion_of(swing(1.0, 1.0))
    for cutoff in (0.0, -1.0, 10.0, 25.0):
        with pytest.raises(OhgestureError, match="between 0 and 10 Hz"):
            smooth_rotations(motion, cutoff)


def test_generate_smooth_low_passes_the_written_motion(tmp_path, capsys):
    write_corpus(tmp_path / "corpus", takes=4, seconds=6, seed=3)
    preprocess("folder", tmp_path / "corpus", tmp_path / "cache",
               PreprocessSettings(fps=15.0, speech_encoder=None, text=False))
    config = load_config(TrainConfig, CONFIGS / "ohgesture_tiny.yaml",
                         ["train.steps=10", "train.batch_size=4"])
    Trainer(config, tmp_path / "cache", tmp_path / "run").fit()
    soundfile.write(tmp_path / "talk.wav", synthesize_take(5, seconds=4.0, seed=1).audio, 16000)
    args = ["generate", "--checkpoint", str(tmp_path / "run" / "checkpoint"),
            "--audio", str(tmp_path / "talk.wav"), "--steps", "3"]
    assert main([*args, "--out", str(tmp_path / "raw.bvh")]) == 0
    assert main([*args, "--smooth", "2", "--out", str(tmp_path / "smooth.bvh")]) == 0
    raw, smoothed = read_bvh(tmp_path / "raw.bvh"), read_bvh(tmp_path / "smooth.bvh")
    assert smoothed.num_frames == raw.num_frames
    expected = smooth_rotations(raw, 2.0).global_positions()
    assert np.abs(smoothed.global_positions() - expected).max() < 1e-2  # the BVH's printed precision
    assert mean_acceleration(expected, 15.0) < mean_acceleration(raw.global_positions(), 15.0)
    capsys.readouterr()
    assert main([*args, "--smooth", "7.5", "--out", str(tmp_path / "bad.bvh")]) == 2
    assert "between 0 and 7.5 Hz" in capsys.readouterr().err and not (tmp_path / "bad.bvh").exists()
