"""What a client learns about the loaded model: ``GET /v1/model`` and the stream's ready message."""

from __future__ import annotations

import numpy as np
import torch

from ohgesture.features.audio import SAMPLE_RATE
from ohgesture.pipeline import GesturePipeline


def model_info(pipe: GesturePipeline) -> dict:
    """Family, frame rate, clip length, the output skeleton (joint names in output order, their parents
    and rest offsets, enough to pose it, and the mannequin the page draws on it), labels, audio
    features, text use, the stream modes, and the CPU threads the server's matrix products run on (the
    last bits of a batch's sums depend on how many: ``ohgesture generate`` gives the same bytes with
    the same count)."""
    from ohgesture.render.body import body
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
        "end_sites": {str(joint): np.asarray(site).tolist() for joint, site in skeleton.end_sites.items()},
        "body": _mannequin(body(skeleton)),
        "emotions": pipe.labels.names,
        "speakers": list(record.get("speakers") or []),
        "audio_features": list(record["audio_features"]),
        "text": bool(record["text"]),
        "stream_modes": stream_modes(pipe),
        "sample_rate": SAMPLE_RATE,
        "threads": torch.get_num_threads(),
    }


def _mannequin(mannequin) -> dict:
    """The mannequin of :mod:`ohgesture.render.body`: bones as (parent, end) pairs (``end`` < 0: the
    End Site of joint ``-1 - end``), their radii, and the head sphere in the head joint's frame."""
    return {"bones": mannequin.bones.tolist(), "radii": mannequin.radii.tolist(), "head": mannequin.head,
            "head_radius": mannequin.head_radius, "head_offset": mannequin.head_offset.tolist()}
