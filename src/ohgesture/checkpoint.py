"""Checkpoint directories: the one format every trained model of ohgesture is saved in.

A checkpoint is a directory holding

- ``config.json``: the full resolved configuration (model, representation, features, label sets, ...);
- ``model.safetensors``: the weights to sample with (the EMA weights for diffusion models);
- ``normalizer.safetensors``: feature statistics (mean, std, ...), when the model has them;
- ``skeleton.bvh``: the rest pose outputs are written on, when the model makes motion;
- ``trainer_state.pt``: optimizer, step and RNG states, for ``--resume`` (optional).

The directory is written under a temporary name and renamed into place, so a crash never leaves a
half-written checkpoint and an existing one is replaced only by a complete one. Reading checks every
file (:func:`load_checkpoint`, by :mod:`ohgesture.checkpoint_files`' headers first): loading, ``--resume``
and ``ohgesture info`` (the headers only, without torch) refuse a damaged checkpoint with the same
one-line reason.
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
from ohgesture.checkpoint_files import (
    CONFIG,
    NORMALIZER,
    SKELETON,
    TRAINER_STATE,
    WEIGHTS,
    CheckpointError,
    first_line,
    inspect_checkpoint,
    weights_metadata,
)
from ohgesture.errors import OhgestureError
from ohgesture.motion import Motion, Skeleton, write_bvh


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
            problem = f"{type(error).__name__}: {first_line(error)}"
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
            save_file(_contiguous(weights), staging / WEIGHTS, metadata=weights_metadata(config))
            if normalizer:
                save_file(_contiguous(normalizer), staging / NORMALIZER)
            if skeleton is not None:
                write_bvh(rest_pose(skeleton), staging / SKELETON)
            if trainer_state is not None:
                torch.save(trainer_state, staging / TRAINER_STATE)
        except (OSError, OhgestureError, SafetensorError, RuntimeError) as error:
            # a full disk surfaces as any of these (torch: "PytorchStreamWriter failed writing file")
            raise CheckpointError(directory, f"cannot be written ({first_line(error)})") from None
    return directory


def load_checkpoint(directory: str | os.PathLike) -> Checkpoint:
    """Read and check a checkpoint directory: the checks of
    :func:`~ohgesture.checkpoint_files.inspect_checkpoint` (a one-line :class:`CheckpointError` naming
    the file and the problem), then the tensors."""
    files = inspect_checkpoint(directory)
    weights = _read_tensors(files.weights.path)
    normalizer = _read_tensors(files.normalizer.path) if files.normalizer else {}
    return Checkpoint(files.directory, files.config, weights, normalizer, files.skeleton)


def _read_tensors(path: Path) -> dict[str, torch.Tensor]:
    """The tensors of a file whose header :func:`inspect_checkpoint` checked (it may change since)."""
    try:
        tensors = load_file(path)
    except (OSError, SafetensorError) as error:
        problem = first_line(error)
        raise CheckpointError(path, f"is empty, truncated or not safetensors ({problem})") from None
    return tensors


def rest_pose(skeleton: Skeleton, fps: float = 30.0) -> Motion:
    """A one-frame motion with every joint at its rest offset and identity rotation."""
    rotations = np.zeros((1, skeleton.num_joints, 4))
    rotations[..., 0] = 1.0
    return Motion(skeleton, rotations, skeleton.offsets[None, 0], fps)


def _contiguous(tensors: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    return {name: tensor.detach().cpu().contiguous() for name, tensor in tensors.items()}

