"""A checkpoint directory's files, read and checked without torch: what loading and ``ohgesture info`` share.

A safetensors header (each tensor's name, dtype, shape and byte offsets, then the data) is read and
checked against the file's size by the ``safetensors`` library in milliseconds, where importing torch
takes over a second; so every check of :func:`inspect_checkpoint` works on headers, and
:func:`ohgesture.checkpoint.load_checkpoint` runs it before reading the tensors themselves.

Whether a gesture model's weights fit its ``config.json`` is known without building the model: the
weights file records in its header metadata the model they were saved as (:func:`architecture`: the
family, its settings and the data's dimensions, what ``build_model`` is given), and a ``config.json``
whose model differs from that record is refused. That is stricter than loading the weights into the
model built from the config: settings that change no shape (heads, prediction target, attention
window) would load without complaint and sample nonsense.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from safetensors import SafetensorError, safe_open

from ohgesture.data.compatibility import setting_changes
from ohgesture.errors import InputFileError
from ohgesture.motion import Skeleton, read_bvh

CONFIG = "config.json"
WEIGHTS = "model.safetensors"
NORMALIZER = "normalizer.safetensors"
SKELETON = "skeleton.bvh"
TRAINER_STATE = "trainer_state.pt"
GESTURE_MODEL = "ohgesture-gesture-model"
GESTURE_MODEL_KEYS = ("model", "train_config", "dims", "fps", "representation", "joints", "labels",
                      "audio_features", "text", "clip_frames", "seed_frames", "preprocess")
"""What a gesture model's ``config.json`` must hold to be used."""
ARCHITECTURE = "ohgesture.architecture"
"""The key, in the weights' header metadata, of the model they were saved as (JSON)."""


class CheckpointError(InputFileError):
    """A directory that is not a checkpoint, or one that does not fit what is asked of it."""


@dataclass(frozen=True)
class TensorHeader:
    """What a safetensors file's header says: the tensors' shapes and dtypes, and the file's metadata."""

    path: Path
    shapes: dict[str, tuple[int, ...]]
    dtypes: dict[str, str]
    metadata: dict[str, str]

    @property
    def numel(self) -> int:
        """The number of values in all the tensors (the parameter count, for weights)."""
        return sum(math.prod(shape) for shape in self.shapes.values())


@dataclass(frozen=True)
class CheckpointFiles:
    """What :func:`inspect_checkpoint` returns: the config, the tensor headers and the skeleton."""

    directory: Path
    config: dict[str, Any]
    weights: TensorHeader
    normalizer: TensorHeader | None
    skeleton: Skeleton | None


def inspect_checkpoint(directory: str | os.PathLike) -> CheckpointFiles:
    """Read and check a checkpoint directory but for the tensors' values; a one-line
    :class:`CheckpointError` naming the file and the problem when it is not a usable one (missing,
    empty, truncated or foreign files; a gesture model's config lacking keys, whose dims disagree with
    its statistics or skeleton, or whose model is not the one its weights were saved as)."""
    directory = Path(directory)
    if not directory.is_dir():
        raise CheckpointError(directory, "no such checkpoint directory")
    for required in (CONFIG, WEIGHTS):
        if not (directory / required).is_file():
            raise CheckpointError(directory, f"not a checkpoint (no {required})")
    config = read_config(directory / CONFIG)
    weights = read_header(directory / WEIGHTS)
    gesture_model = config.get("format") == GESTURE_MODEL
    if gesture_model and not (directory / NORMALIZER).is_file():
        raise CheckpointError(directory, f"has no {NORMALIZER} (the feature statistics it was trained with)")
    if gesture_model and not (directory / SKELETON).is_file():
        raise CheckpointError(directory, f"has no {SKELETON} (the skeleton its outputs are written on)")
    normalizer = read_header(directory / NORMALIZER) if (directory / NORMALIZER).exists() else None
    skeleton = read_bvh(directory / SKELETON).skeleton if (directory / SKELETON).exists() else None
    files = CheckpointFiles(directory, config, weights, normalizer, skeleton)
    if gesture_model:
        _check_gesture_model(files)
    return files


def read_config(path: Path) -> dict[str, Any]:
    try:
        config = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise CheckpointError(path, f"is not readable JSON ({first_line(error)})") from None
    if not isinstance(config, dict):
        raise CheckpointError(path, "is not a JSON object")
    return config


def read_header(path: Path) -> TensorHeader:
    """A safetensors file's header, refused when it is not one or its size is not what the header says."""
    try:
        with safe_open(path, framework="numpy") as file:
            slices = [(name, file.get_slice(name)) for name in file.keys()]  # noqa: SIM118 - not iterable
            shapes = {name: tuple(tensor.get_shape()) for name, tensor in slices}
            dtypes = {name: tensor.get_dtype() for name, tensor in slices}
            metadata = dict(file.metadata() or {})
    except (OSError, SafetensorError) as error:
        problem = first_line(error)
        raise CheckpointError(path, f"is empty, truncated or not safetensors ({problem})") from None
    if not shapes:
        raise CheckpointError(path, "holds no tensors")
    return TensorHeader(path, shapes, dtypes, metadata)


def architecture(config: dict[str, Any]) -> dict[str, Any]:
    """What the model a gesture checkpoint's weights belong to is built from: the family's name, its
    settings (``train_config.model.<name>``) and the data's dimensions."""
    name = config["model"]
    return {"model": name, name: config["train_config"]["model"][name], "dims": config["dims"]}


def weights_metadata(config: dict[str, Any]) -> dict[str, str] | None:
    """The header metadata a checkpoint's weights are saved with: for a gesture model, its architecture."""
    if config.get("format") != GESTURE_MODEL:
        return None
    return {ARCHITECTURE: json.dumps(architecture(config), sort_keys=True)}


def _check_gesture_model(files: CheckpointFiles) -> None:
    """The facts a gesture model is used with agree with each other: config keys, statistics, skeleton,
    and the model its weights were saved as."""
    config, config_path = files.config, files.directory / CONFIG
    missing = [key for key in GESTURE_MODEL_KEYS if key not in config]
    if missing:
        raise CheckpointError(config_path, f"lacks {', '.join(missing)}")
    statistics = files.normalizer.shapes
    dims = config["dims"]
    motion = (dims.get("num_joints"), dims.get("channels"))
    found = statistics.get("motion_mean", ())
    if found != motion:
        raise CheckpointError(config_path, f"dims say motion features of shape {motion}, "
                                           f"{NORMALIZER} has {found or 'none'}")
    audio = sum(statistics[f"{n}_mean"][-1] for n in config["audio_features"] if f"{n}_mean" in statistics)
    if audio != dims.get("audio_dim"):
        raise CheckpointError(config_path, f"dims say audio_dim {dims.get('audio_dim')}, but the statistics "
                                           f"of {', '.join(config['audio_features'])} have {audio}")
    absent = [name for name in config["joints"] if name not in files.skeleton.names]
    if absent:
        shown = ", ".join(absent[:5])
        raise CheckpointError(files.directory / SKELETON, f"lacks the model's joints {shown}")
    changes = _architecture_changes(files)
    if changes:
        raise CheckpointError(config_path, f"the weights do not fit it: {WEIGHTS} was saved for other model "
                                           f"settings ({', '.join(changes[:3])})")


def _architecture_changes(files: CheckpointFiles) -> list[str] | None:
    """``"key saved -> now"`` for each model setting of ``config.json`` that differs from the one its
    weights were saved as; None for weights saved before checkpoints recorded it."""
    recorded = files.weights.metadata.get(ARCHITECTURE)
    if recorded is None:
        return None
    try:
        saved = json.loads(recorded)
    except ValueError:
        raise CheckpointError(files.weights.path, f"has an unreadable {ARCHITECTURE} record") from None
    try:
        now = architecture(files.config)
    except (KeyError, TypeError):
        where = f"train_config.model.{files.config['model']}"
        raise CheckpointError(files.directory / CONFIG, f"lacks the model's settings ({where})") from None
    return setting_changes(saved, now)


def first_line(error: BaseException) -> str:
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__
