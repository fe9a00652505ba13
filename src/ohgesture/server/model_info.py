"""What a client learns about the loaded model: ``GET /v1/model`` and the stream's ready message."""

from __future__ import annotations

from ohgesture.features.audio import SAMPLE_RATE
from ohgesture.pipeline import GesturePipeline


def model_info(pipe: GesturePipeline) -> dict:
    """Family, frame rate, clip length, the output skeleton (joint names in output order, their parents
    and rest offsets, enough to pose it), labels, audio features, text use and the stream modes."""
    from ohgesture.streaming import stream_modes

    skeleton = pipe.full_skeleton.reordered(pipe.full_skeleton.depth_first_order())
    record = pipe.record
    return {
        "family": record["model"],
        "fps": pipe.fps,
        "clip_frames": pipe.clip_frames,
        "seed_frames": pipe.seed_frames,
        "joints": skeleton.names,
        "parents": skeleton.parents.tolist(),
        "offsets": skeleton.offsets.tolist(),
        "emotions": pipe.labels.names,
        "speakers": list(record.get("speakers") or []),
        "audio_features": list(record["audio_features"]),
        "text": bool(record["text"]),
        "stream_modes": stream_modes(pipe),
        "sample_rate": SAMPLE_RATE,
    }
