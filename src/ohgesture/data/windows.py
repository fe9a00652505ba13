"""Training windows over a feature cache, read lazily from memory-mapped take files.

A window is ``clip_frames`` frames of one take with ``seed_frames`` frames before it (the OHGesture seed
gesture ``s``), plus the aligned audio and text features and the take's labels. Take files are
safetensors, opened memory-mapped, so only the frames of the windows asked for are read: a 76-hour
corpus does not have to fit in memory.

With ``audio_lookahead`` (ours, for look-ahead streaming; both papers train on whole windows) that
share of the windows has its audio features hidden after a random frame, uniform over the window:
zeros, the normalised features' mean, as the stream shows the model audio not yet spoken.

EMoG's variable-length strategy (``variable_length=True``): windows of 150 frames every 50 frames, each
with a random proportional mask that keeps the first ``ceil(p * 150)`` frames, ``p`` uniform in
``[min_fraction, 1]``; ``mask`` marks the frames that count in the loss.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors import safe_open
from torch.utils.data import Dataset

from ohgesture.data.normalize import NORMALIZED, load_statistics, normalize
from ohgesture.data.preprocess import INDEX
from ohgesture.errors import OhgestureError


@dataclass(frozen=True)
class WindowSettings:
    """How windows are cut: length, stride, seed frames, EMoG's variable-length masking, features."""

    clip_frames: int = 88
    stride: int = 10
    seed_frames: int = 8
    variable_length: bool = False
    min_fraction: float = 0.3
    audio_features: tuple[str, ...] = ("acoustic", "speech")
    text: bool = True  # the transcript features, when the cache has them
    normalize: bool = True
    audio_lookahead: float = 0.0  # share of windows whose audio is hidden after a random frame


class Cache:
    """A preprocessed feature cache: its index, statistics and take files."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        try:
            self.index: dict[str, Any] = json.loads((self.folder / INDEX).read_text(encoding="utf-8"))
        except (OSError, ValueError) as error:
            raise OhgestureError(f"{self.folder}: not a feature cache ({error})") from None

    @cached_property
    def statistics(self) -> dict[str, np.ndarray]:
        return load_statistics(self.folder)

    def takes(self, split: str | None = None) -> list[dict[str, Any]]:
        return [t for t in self.index["takes"] if split is None or t["split"] == split]

    @property
    def fps(self) -> float:
        return float(self.index["fps"])

    def label_names(self) -> list[str]:
        return list(self.index["labels"]["names"])

    def emotion_id(self, take: dict[str, Any]) -> int:
        """Index of the take's emotion in the cache's label set, or -1 (unlabelled: the null emotion)."""
        names = self.label_names()
        return names.index(take["emotion"]) if take["emotion"] in names else -1

    def speaker_id(self, take: dict[str, Any]) -> int:
        speakers = self.index["speakers"]
        return speakers.index(take["speaker"]) if take["speaker"] in speakers else -1

    def read(self, take: dict[str, Any], name: str, start: int, stop: int) -> np.ndarray:
        """Frames ``start:stop`` of one array of a take, read through the memory map."""
        with safe_open(self.folder / take["file"], framework="numpy") as file:
            return file.get_slice(name)[start:stop]


class WindowDataset(Dataset):
    """Windows of one split of a cache, as dicts of float32 tensors (normalised when asked).

    Each item: ``motion`` (N, J, C), ``seed`` (S, J, C) (zeros with ``has_seed`` False at a take's
    start), ``audio`` (N, Da) (the chosen audio features side by side), ``text`` (N, Dt) when the cache
    has text and ``settings.text`` asks for it, ``semantic`` (N,), ``mask`` (N,) bool, ``emotion`` and
    ``speaker`` ids (-1: unknown).
    """

    def __init__(self, cache: Cache | str | Path, split: str = "train",
                 settings: WindowSettings | None = None, seed: int = 0):
        self.cache = cache if isinstance(cache, Cache) else Cache(cache)
        self.settings = settings or WindowSettings()
        self.seed = seed
        self.epoch = 0
        self.takes = self.cache.takes(split)
        self.windows = self._cut(self.takes)  # (W, 2): take position, first frame of the clip
        short = [take["name"] for take in self.takes if take["frames"] < self.settings.clip_frames]
        if short and len(self.windows):
            warnings.warn(f"{len(short)} take(s) of the {split} split are shorter than one clip "
                          f"({self.settings.clip_frames} frames) and left out: {', '.join(short)}",
                          stacklevel=2)
        if not len(self.windows):
            raise OhgestureError(f"{self.cache.folder}: the {split} split has no take of "
                                 f"{self.settings.clip_frames} frames or more")
        missing = [f for f in self.settings.audio_features if f not in self.cache.index["features"]]
        self.audio_features = [f for f in self.settings.audio_features if f not in missing]

    def _cut(self, takes: Sequence[dict[str, Any]]) -> np.ndarray:
        clip, stride = self.settings.clip_frames, self.settings.stride
        rows = [(i, start) for i, take in enumerate(takes)
                for start in range(0, take["frames"] - clip + 1, stride)]
        return np.array(rows, dtype=np.int64).reshape(-1, 2)

    def set_epoch(self, epoch: int) -> None:
        """Change the random masks of the variable-length strategy (deterministic per epoch and item)."""
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.windows)

    def __getitem__(self, key: int | tuple[int, int]) -> dict[str, torch.Tensor]:
        """Window ``key``, or ``(index, epoch)``: the epoch picks the variable-length mask, so a
        sampler can ask for any epoch's version from any worker process."""
        index, epoch = key if isinstance(key, tuple) else (key, self.epoch)
        position, start = (int(v) for v in self.windows[index])
        take = self.takes[position]
        clip, seed_frames = self.settings.clip_frames, self.settings.seed_frames
        stop = start + clip
        seed_start = max(start - seed_frames, 0)
        motion = self.cache.read(take, "motion", seed_start, stop)  # (S' + N, J, C)
        item: dict[str, Any] = {"motion": self._normal(motion[start - seed_start:], "motion")}
        seed = np.zeros((seed_frames, *motion.shape[1:]), dtype=np.float32)
        has_seed = start >= seed_frames
        if seed_frames and has_seed:
            seed = self._normal(motion[:seed_frames], "motion")
        item["seed"] = seed
        item["has_seed"] = has_seed
        audio = [self._normal(self.cache.read(take, name, start, stop), name) for name in self.audio_features]
        if audio:
            item["audio"] = np.concatenate(audio, axis=-1)
            item["audio"][self._audio_cut(index, epoch):] = 0.0
        if self.settings.text and "text" in self.cache.index["features"]:
            item["text"] = self.cache.read(take, "text", start, stop)
        item["semantic"] = self.cache.read(take, "semantic", start, stop)
        item["mask"] = self._mask(index, epoch)
        item["emotion"] = self.cache.emotion_id(take)
        item["speaker"] = self.cache.speaker_id(take)
        return {key: torch.as_tensor(np.asarray(value)) for key, value in item.items()}

    def _normal(self, values: np.ndarray, name: str) -> np.ndarray:
        if not self.settings.normalize or name not in NORMALIZED:
            return values.astype(np.float32)
        return normalize(values, self.cache.statistics, name)

    def _audio_cut(self, index: int, epoch: int) -> int:
        """The frame from which the window's audio is hidden (``clip_frames``: none), per epoch and item."""
        clip = self.settings.clip_frames
        rng = np.random.default_rng([self.seed, epoch, index, 1])  # apart from the variable-length draw
        if self.settings.audio_lookahead == 0.0 or rng.uniform() >= self.settings.audio_lookahead:
            return clip
        return int(rng.integers(0, clip + 1))

    def _mask(self, index: int, epoch: int) -> np.ndarray:
        clip = self.settings.clip_frames
        mask = np.ones(clip, dtype=bool)
        if self.settings.variable_length:
            rng = np.random.default_rng([self.seed, epoch, index])
            keep = math.ceil(rng.uniform(self.settings.min_fraction, 1.0) * clip)
            mask[keep:] = False
        return mask


def motion_windows(cache: Cache | str | Path, split: str, length: int,
                   stride: int) -> tuple[np.ndarray, np.ndarray]:
    """Raw motion windows of a split, flattened per frame: (N, length, J * C), and each window's
    emotion id (N,) (-1: unlabelled). For the metric models (FGD encoder, emotion probe), which
    normalise their inputs themselves."""
    cache = cache if isinstance(cache, Cache) else Cache(cache)
    windows, emotions = [], []
    for take in cache.takes(split):
        motion = cache.read(take, "motion", 0, take["frames"])  # (T, J, C)
        motion = motion.reshape(len(motion), -1)
        starts = range(0, len(motion) - length + 1, stride)
        windows += [motion[start:start + length] for start in starts]
        emotions += [cache.emotion_id(take)] * len(starts)
    if not windows:
        raise OhgestureError(f"{cache.folder}: the {split} split has no take of {length} frames or more")
    return np.stack(windows).astype(np.float32), np.array(emotions, dtype=np.int64)
