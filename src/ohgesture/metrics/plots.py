"""The figures people look at beside the numbers: a t-SNE of motion windows by emotion (as EMoG's
Figure 4), beat alignment over time, per-joint speed profiles, and speed against the speech's onsets.
PNG files, written atomically."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from sklearn.manifold import TSNE

from ohgesture.atomic import atomic_path
from ohgesture.metrics.beat_align import joint_speeds, mean_speed, onset_envelope
from ohgesture.metrics.errors import MetricError, finite_array

DPI = 120


def plot_tsne(features, labels, label_names: Sequence[str], path: str | os.PathLike, seed: int = 0) -> Path:
    """2-D t-SNE of windows or their embeddings (N, ...), one colour per emotion label (N,) indices.

    Perplexity is 30, or a third of the windows when there are fewer than 91 (t-SNE needs it below N).
    """
    points = finite_array("t-SNE features", features, ndim=(2, 3, 4))
    points = points.reshape(len(points), -1)
    classes = np.asarray(labels, dtype=np.int64)
    if len(points) < 3 or len(classes) != len(points):
        raise MetricError(f"t-SNE needs at least 3 windows with one label each, not {len(points)} windows "
                          f"and {len(classes)} labels")
    if classes.min() < 0 or classes.max() >= len(label_names):
        raise MetricError(f"labels must index the {len(label_names)} label names")
    perplexity = min(30.0, (len(points) - 1) / 3)
    xy = TSNE(perplexity=perplexity, init="pca", random_state=seed).fit_transform(points)  # (N, 2)
    figure = Figure(figsize=(6, 5))
    axes = figure.subplots()
    for index, name in enumerate(label_names):
        chosen = classes == index
        if chosen.any():
            axes.scatter(xy[chosen, 0], xy[chosen, 1], s=8, label=name)
    axes.set(title="t-SNE of motion windows", xticks=[], yticks=[])
    axes.legend(markerscale=2, fontsize="small")
    return _save(figure, path)


def plot_beat_alignment(audio_beats, speed_curve, fps: float, motion_beats, path: str | os.PathLike) -> Path:
    """Mean joint speed (T,) over time, its minima (motion beats) as dots and audio onsets as lines."""
    speed = finite_array("speed curve", speed_curve, ndim=1)
    audio = finite_array("audio beats", audio_beats, ndim=1)
    motion = finite_array("motion beats", motion_beats, ndim=1)
    if len(speed) < 2:
        raise MetricError(f"a speed curve of {len(speed)} frames cannot be plotted")
    times = np.arange(len(speed)) / fps
    figure = Figure(figsize=(float(np.clip(times[-1] / 2, 6.0, 24.0)), 3))
    axes = figure.subplots()
    axes.vlines(audio, 0, 1, transform=axes.get_xaxis_transform(), colors="tab:orange", alpha=0.5,
                label="audio onsets")
    axes.plot(times, speed, color="tab:blue", linewidth=1, label="mean joint speed")
    axes.plot(motion, np.interp(motion, times, speed), "o", color="tab:green", markersize=3,
              label="motion beats")
    axes.set(xlabel="time (s)", ylabel="speed", xlim=(0, times[-1]))
    axes.legend(loc="upper right", fontsize="small")
    return _save(figure, path)


def plot_speed_profiles(positions, fps: float, joint_names: Sequence[str], path: str | os.PathLike) -> Path:
    """Speed of every joint over time as a heat map, one row per joint of positions (T, J, 3)."""
    speeds = joint_speeds(positions, fps)  # (T, J)
    if len(joint_names) != speeds.shape[1]:
        raise MetricError(f"{len(joint_names)} joint names for {speeds.shape[1]} joints")
    height = max(3.0, 0.12 * len(joint_names) + 1.0)
    figure = Figure(figsize=(10, height))
    axes = figure.subplots()
    image = axes.imshow(speeds.T, aspect="auto", origin="lower", cmap="magma", interpolation="nearest",
                        extent=(0, len(speeds) / fps, -0.5, len(joint_names) - 0.5))
    axes.set_yticks(range(len(joint_names)), joint_names, fontsize=5 if len(joint_names) > 30 else 8)
    axes.set(xlabel="time (s)", title="joint speed")
    figure.colorbar(image, ax=axes, label="units per second")
    return _save(figure, path)


def plot_speed_and_onsets(motions: dict[str, np.ndarray], fps: float, audio, sr: int,
                          path: str | os.PathLike) -> Path:
    """Mean joint speed over time of each motion's positions (T, J, 3) (e.g. "true", "generated") on
    one axis, and the speech's onset-strength envelope below it, on a shared time axis: the curves that
    :func:`speed_onset_correlation` correlates, and the acceleration a jittery motion shows."""
    if not motions:
        raise MetricError("no motion to plot")
    curves = {name: mean_speed(positions, fps) for name, positions in motions.items()}  # (T,) each
    times, strength = onset_envelope(audio, sr, fps)
    seconds = max(len(c) for c in curves.values()) / fps
    figure = Figure(figsize=(float(np.clip(seconds / 1.5, 6.0, 14.0)), 4.5))
    speed_axes, onset_axes = figure.subplots(2, 1, sharex=True, height_ratios=(2, 1))
    for name, curve in curves.items():
        speed_axes.plot(np.arange(len(curve)) / fps, curve, linewidth=1, label=name)
    speed_axes.set(ylabel="mean joint speed (units/s)", xlim=(0, seconds))
    speed_axes.legend(loc="upper right", fontsize="small")
    onset_axes.plot(times, strength, color="tab:gray", linewidth=1)
    onset_axes.set(xlabel="time (s)", ylabel="onset strength")
    return _save(figure, path)


def _save(figure: Figure, path: str | os.PathLike) -> Path:
    path = Path(path)
    figure.tight_layout()
    with atomic_path(path) as temporary:
        figure.savefig(temporary, format="png", dpi=DPI)
    return path
