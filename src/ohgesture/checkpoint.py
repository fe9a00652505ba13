"""Checkpoint directories: the one format every trained model of ohgesture is saved in.

A checkpoint is a directory holding

- ``config.json``: the full resolved configuration (model, representation, features, label sets, ...);
- ``model.safetensors``: the weights to sample with (the EMA weights for diffusion models);
- ``normalizer.safetensors``: feature statistics (mean, std, ...), when the model has them;
- ``skeleton.bvh``: the rest pose outputs are written on, when the model makes motion;
- ``trainer_state.pt``: optimizer, step and RNG states, for ``--resume`` (optional).

The directory is written under a temporary name and renamed into place, so a crash never leaves a
half-written checkpoint and an existing one is replaced only by a complete one. Reading checks every
file (:func:`load_checkpoint`): loading, ``--resume`` and ``ohgesture info`` refuse a damaged checkpoint
with the same one-line reason.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from ohgesture.atomic import atomic_directory
from ohgesture.errors import InputFileError, OhgestureError
from ohgesture.motion import Motion, Skeleton, read_bvh, write_bvh

CONFIG = "config.json"
WEIGHTS = "model.safetensors"
NORMALIZER = "normalizer.safetensors"
SKELETON = "skeleton.bvh"
TRAINER_STATE = "trainer_state.pt"
GESTURE_MODEL = "ohgesture-gesture-model"
GESTURE_MODEL_KEYS = ("model", "train_config", "dims", "fps", "representation", "joints", "labels",
                      "audio_features", "text", "clip_frames", "seed_frames", "preprocess")
"""What a gesture model's ``config.json`` must hold to be used."""


class CheckpointError(InputFileError):
    """A directory that is not a checkpoint, or one that does not fit what is asked of it."""


@dataclass
class Checkpoint:
    """What :func:`load_checkpoint` returns; ``trainer_state`` is read only on request."""

    directory: Path
    config: dict[str, Any]
    weights: dict[str, torch.Tensor]
    normalizer: dict[str, torch.Tensor]
    skeleton: Skeleton | None

    def trainer_state(self) -> dict[str, Any] | None:
        """The optimizer, step and RNG states, or None when the checkpoint has none."""
        path = self.directory / TRAINER_STATE
        if not path.exists():
            return None
        try:
            state = torch.load(path, map_location="cpu", weights_only=False)
        except Exception as error:  # torch raises RuntimeError, EOFError, UnpicklingError, ... for a bad file
            problem = f"{type(error).__name__}: {_first_line(error)}"
            raise CheckpointError(path, f"is damaged ({problem})") from None
        if not isinstance(state, dict) or "step" not in state:
            raise CheckpointError(path, "is not a trainer state (no step)")
        return state


def save_checkpoint(
    directory: str | os.PathLike,
    *,
    config: dict[str, Any],
    weights: dict[str, torch.Tensor],
    normalizer: dict[str, torch.Tensor] | None = None,
    skeleton: Skeleton | None = None,
    trainer_state: dict[str, Any] | None = None,
) -> Path:
    """Write a checkpoint directory atomically and return its path."""
    directory = Path(directory)
    with atomic_directory(directory) as staging:
        try:
            (staging / CONFIG).write_text(json.dumps(config, indent=2, sort_keys=True), encoding="utf-8")
            save_file(_contiguous(weights), staging / WEIGHTS)
            if normalizer:
                save_file(_contiguous(normalizer), staging / NORMALIZER)
            if skeleton is not None:
                write_bvh(rest_pose(skeleton), staging / SKELETON)
            if trainer_state is not None:
                torch.save(trainer_state, staging / TRAINER_STATE)
        except (OSError, OhgestureError, SafetensorError, RuntimeError) as error:
            # a full disk surfaces as any of these (torch: "PytorchStreamWriter failed writing file")
            raise CheckpointError(directory, f"cannot be written ({_first_line(error)})") from None
    return directory


def load_checkpoint(directory: str | os.PathLike) -> Checkpoint:
    """Read and check a checkpoint directory; a one-line :class:`CheckpointError` naming the file and
    the problem when it is not a usable one (missing, empty, truncated or foreign files; a gesture
    model's config lacking keys, or whose dims disagree with its statistics or skeleton)."""
    directory = Path(directory)
    if not directory.is_dir():
        raise CheckpointError(directory, "no such checkpoint directory")
    for required in (CONFIG, WEIGHTS):
        if not (directory / required).is_file():
            raise CheckpointError(directory, f"not a checkpoint (no {required})")
    config = _read_config(directory / CONFIG)
    weights = _read_tensors(directory / WEIGHTS)
    gesture_model = config.get("format") == GESTURE_MODEL
    if gesture_model and not (directory / NORMALIZER).is_file():
        raise CheckpointError(directory, f"has no {NORMALIZER} (the feature statistics it was trained with)")
    if gesture_model and not (directory / SKELETON).is_file():
        raise CheckpointError(directory, f"has no {SKELETON} (the skeleton its outputs are written on)")
    normalizer = _read_tensors(directory / NORMALIZER) if (directory / NORMALIZER).exists() else {}
    skeleton = read_bvh(directory / SKELETON).skeleton if (directory / SKELETON).exists() else None
    checkpoint = Checkpoint(directory, config, weights, normalizer, skeleton)
    if gesture_model:
        _check_gesture_model(checkpoint)
    return checkpoint


def _read_config(path: Path) -> dict[str, Any]:
    try:
        config = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise CheckpointError(path, f"is not readable JSON ({_first_line(error)})") from None
    if not isinstance(config, dict):
        raise CheckpointError(path, "is not a JSON object")
    return config


def _read_tensors(path: Path) -> dict[str, torch.Tensor]:
    try:
        tensors = load_file(path)
    except (OSError, SafetensorError) as error:
        problem = _first_line(error)
        raise CheckpointError(path, f"is empty, truncated or not safetensors ({problem})") from None
    if not tensors:
        raise CheckpointError(path, "holds no tensors")
    return tensors


def _check_gesture_model(checkpoint: Checkpoint) -> None:
    """The facts a gesture model is used with agree with each other: config keys, statistics, skeleton."""
    config, config_path = checkpoint.config, checkpoint.directory / CONFIG
    missing = [key for key in GESTURE_MODEL_KEYS if key not in config]
    if missing:
        raise CheckpointError(config_path, f"lacks {', '.join(missing)}")
    dims = config["dims"]
    motion = (dims.get("num_joints"), dims.get("channels"))
    found = tuple(checkpoint.normalizer.get("motion_mean", torch.zeros(0)).shape)
    if found != motion:
        raise CheckpointError(config_path, f"dims say motion features of shape {motion}, "
                                           f"{NORMALIZER} has {found or 'none'}")
    audio = sum(int(checkpoint.normalizer[f"{n}_mean"].shape[-1]) for n in config["audio_features"]
                if f"{n}_mean" in checkpoint.normalizer)
    if audio != dims.get("audio_dim"):
        raise CheckpointError(config_path, f"dims say audio_dim {dims.get('audio_dim')}, but the statistics "
                                           f"of {', '.join(config['audio_features'])} have {audio}")
    absent = [name for name in config["joints"] if name not in checkpoint.skeleton.names]
    if absent:
        shown = ", ".join(absent[:5])
        raise CheckpointError(checkpoint.directory / SKELETON, f"lacks the model's joints {shown}")


def _first_line(error: BaseException) -> str:
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__


def rest_pose(skeleton: Skeleton, fps: float = 30.0) -> Motion:
    """A one-frame motion with every joint at its rest offset and identity rotation."""
    rotations = np.zeros((1, skeleton.num_joints, 4))
    rotations[..., 0] = 1.0
    return Motion(skeleton, rotations, skeleton.offsets[None, 0], fps)


def _contiguous(tensors: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    return {name: tensor.detach().cpu().contiguous() for name, tensor in tensors.items()}

