"""Evaluation: generate for every take of a cache's split and score it with the field's metrics, with
the baselines (ground truth, mean pose, a random real clip, noise) scored by the same code beside it.

Metrics (definitions in :mod:`ohgesture.metrics`): FGD in raw feature space, and in the latent space of
a trained FGD encoder when one is given; BeatAlign (BEAT's definition, sigma 0.3 s, at the true sample
rate) and the speed-onset correlation; the GENEA smoothness measures (mean acceleration and jerk of
joint positions at the checkpoint's frame rate, and their ratios to the ground truth's); SRGR on Euler
angles weighted by the semantic scores; L1 diversity; and, with an emotion probe, how often the
requested emotion is recognised.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ohgesture.atomic import atomic_write_text
from ohgesture.data.compatibility import checkpoint_cache_changes
from ohgesture.data.normalize import normalize
from ohgesture.data.windows import Cache
from ohgesture.errors import OhgestureError
from ohgesture.features.audio import load_audio
from ohgesture.generation_options import DEFAULT_SAMPLER, DEFAULT_SPACING, DEFAULT_STEPS, spacing_for
from ohgesture.metrics import (
    MetricError,
    audio_beats,
    baselines,
    beat_align,
    evaluate_probe,
    fgd,
    l1_diversity,
    load_emotion_probe,
    load_motion_encoder,
    motion_beats,
    raw_fgd,
    smoothness_scores,
    speed_onset_correlation,
    srgr,
    windows_of,
)
from ohgesture.motion import Motion, decode, encode
from ohgesture.motion.rotations import quat_to_euler
from ohgesture.motion.subsets import subset_motion
from ohgesture.pipeline import GesturePipeline

SAMPLE_RATE = 16000
SYSTEMS = ("model", "ground_truth", "mean_pose", "random_clip", "noise")


TAKES_PER_BATCH = 16
"""Takes generated per group, between progress reports (each take's clips are denoised side by side in
the pipeline's parallel schedule)."""


def evaluate(
    checkpoint: str | Path,
    data: str | Path,
    split: str = "test",
    *,
    fgd_encoder=None,
    emotion_probe=None,
    steps: int = DEFAULT_STEPS,
    guidance: float = 1.0,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """Scores of the model and the baselines on ``split`` of the cache at ``data``."""
    pipe = GesturePipeline.from_pretrained(checkpoint)
    cache = Cache(data)
    changes = checkpoint_cache_changes(pipe.record, cache.index, cache.folder)
    if changes:
        raise OhgestureError(f"{cache.folder}: not the kind of data {checkpoint} was trained on "
                             f"({'; '.join(changes)})")
    takes = cache.takes(split)
    if not takes:
        raise OhgestureError(f"{cache.folder}: no takes in the {split} split")
    train = [cache.read(t, "motion", 0, t["frames"]) for t in cache.takes("train")]
    sequences: dict[str, list[np.ndarray]] = {name: [] for name in SYSTEMS}
    for first in range(0, len(takes), TAKES_PER_BATCH):
        group = takes[first : first + TAKES_PER_BATCH]
        sequences["model"] += generate_features(pipe, cache, group, steps, guidance, seed + first)
        for index, take in enumerate(group, start=first):
            real = cache.read(take, "motion", 0, take["frames"])  # (T, J, C) raw features
            for name, values in baselines(real, train, seed=seed + index).items():
                sequences[name].append(values)
        if progress is not None:
            progress(first + len(group), len(takes))
    audio = [load_audio(t["audio"]) if t.get("audio") else None for t in takes]
    semantic = [cache.read(t, "semantic", 0, t["frames"]) for t in takes]
    encoder = load_motion_encoder(fgd_encoder) if fgd_encoder is not None else None
    probe = load_emotion_probe(emotion_probe) if emotion_probe is not None else None
    emotions = np.array([cache.emotion_id(t) for t in takes])
    report = {
        name: score(
            pipe, sequences[name], sequences["ground_truth"], audio, semantic, encoder, probe, emotions
        )
        for name in SYSTEMS
    }
    return {
        "checkpoint": str(checkpoint),
        "data": str(data),
        "split": split,
        "takes": len(takes),
        "sampler": DEFAULT_SAMPLER,
        "steps": steps,
        "spacing": spacing_for(DEFAULT_SPACING, pipe.model.prediction),
        "guidance": guidance,
        "seed": seed,
        "scores": report,
    }


def generate_features(
    pipe: GesturePipeline, cache: Cache, takes: list[dict], steps: int, guidance: float, seed: int
) -> list[np.ndarray]:
    """The model's raw motion features (T, J, C) for cached takes' speech, each in its take's emotion
    and with seed ``seed + i`` for the i-th, in ``generate``'s default (parallel) schedule."""
    inputs, controls = [], []
    for index, take in enumerate(takes):
        names = pipe.record["audio_features"]
        parts = [cache.read(take, name, 0, take["frames"]) for name in names]
        audio = np.concatenate(
            [normalize(p, pipe.statistics, n) for p, n in zip(parts, names, strict=True)], axis=-1
        )
        text = cache.read(take, "text", 0, take["frames"]) if pipe.record["text"] else None
        emotion = take["emotion"] if take["emotion"] in pipe.labels else None
        inputs.append((audio, text))
        controls.append({"emotion": emotion, "guidance": guidance, "steps": steps, "seed": seed + index})
    motions = pipe.generate_batch(inputs, controls)
    return [encode(subset_motion(motion, pipe.skeleton.names), pipe.representation) for motion in motions]


def score(
    pipe: GesturePipeline,
    generated: list[np.ndarray],
    real: list[np.ndarray],
    audio: list,
    semantic: list[np.ndarray],
    encoder,
    probe,
    emotions: np.ndarray,
) -> dict[str, float]:
    """Every metric for one system over all takes (features (T, J, C) per take)."""
    motions = [_motion(pipe, f) for f in generated]
    real_motions = [_motion(pipe, f) for f in real]
    positions = [m.global_positions() for m in motions]
    flat = [f.reshape(len(f), -1) for f in generated]
    real_flat = [f.reshape(len(f), -1) for f in real]
    result = {
        "fgd_raw": raw_fgd(np.concatenate(real_flat), np.concatenate(flat)),
        "l1_diversity": l1_diversity(positions),
        **smoothness_scores(positions, [m.global_positions() for m in real_motions], pipe.fps),
    }
    if encoder is not None:
        window = encoder.config()["window"]
        real_windows = np.concatenate([windows_of(f, window, window // 2) for f in real_flat])
        windows = np.concatenate([windows_of(f, window, window // 2) for f in flat])
        result["fgd"] = fgd(real_windows, windows, encoder)
    with_audio = [(p, a) for p, a in zip(positions, audio, strict=True) if a is not None]
    if with_audio:
        result["beat_align"] = _mean(
            lambda p, a: beat_align(audio_beats(a, SAMPLE_RATE), motion_beats(p, pipe.fps)), with_audio
        )
        result["speed_onset_correlation"] = _mean(
            lambda p, a: speed_onset_correlation(p, pipe.fps, a, SAMPLE_RATE), with_audio
        )
    if any(s.max() > 0 for s in semantic):
        result["srgr"] = float(
            np.mean(
                [
                    srgr(_euler(m), _euler(r), s)
                    for m, r, s in zip(motions, real_motions, semantic, strict=True)
                ]
            )
        )
    if probe is not None and (emotions >= 0).any():
        window = probe.window
        windows, labels = [], []
        for f, e in zip(flat, emotions, strict=True):
            if e >= 0 and len(f) >= window:
                cut = windows_of(f, window, window // 2)
                windows.append(cut)
                labels += [e] * len(cut)
        result["emotion_accuracy"] = float(
            evaluate_probe(probe, np.concatenate(windows), np.array(labels))["accuracy"]
        )
    return {key: None if value is None else float(value) for key, value in result.items()}


def _mean(metric: Callable, items: list[tuple]) -> float | None:
    """Mean of ``metric`` over the takes where it is defined (a still pose has no speed-onset
    correlation and no motion beats); None when it is defined for none."""
    values = []
    for item in items:
        try:
            values.append(metric(*item))
        except MetricError:
            continue
    return float(np.mean(values)) if values else None


def markdown(report: dict[str, Any]) -> str:
    """The scores as a Markdown table, one row per system."""
    metrics = sorted({key for scores in report["scores"].values() for key in scores})
    lines = ["| system | " + " | ".join(metrics) + " |", "|---" * (len(metrics) + 1) + "|"]
    for system, scores in report["scores"].items():
        cells = [f"{scores[m]:.4g}" if scores.get(m) is not None else "n/a" for m in metrics]
        lines.append(f"| {system} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_report(report: dict[str, Any], out: Path) -> Path:
    """``out`` as JSON and ``out`` with ``.md`` as a Markdown table; returns the Markdown path."""
    atomic_write_text(out, json.dumps(report, indent=2))
    table = out.with_suffix(".md")
    atomic_write_text(
        table, f"# Evaluation on {report['split']} ({report['takes']} takes)\n\n{markdown(report)}\n"
    )
    return table


def _motion(pipe: GesturePipeline, features: np.ndarray) -> Motion:
    return decode(features, pipe.skeleton, pipe.fps, pipe.representation)


def _euler(motion: Motion) -> np.ndarray:
    """(T, J, 3) local Euler angles in degrees (ZYX), the form SRGR is defined on."""
    return quat_to_euler(motion.rotations, "ZYX")
