"""Feature normalisation statistics, computed from the train split only.

DiffuseStyleGesture's public code computes its statistics with the validation data included; here
only train takes contribute, so validation and test scores are not fitted to.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np
from safetensors import safe_open
from safetensors.numpy import load_file

from ohgesture.atomic import atomic_save_arrays

NORMALIZER = "normalizer.safetensors"
NORMALIZED = ("motion", "acoustic", "speech")
MIN_STD = 1e-4  # below it a channel is still: it never moves in the train split (fixed joints, padding)


def compute_statistics(files: Iterable[Path]) -> dict[str, np.ndarray]:
    """``{name}_mean`` and ``{name}_std`` over all frames of the given take files, per channel, and
    ``{name}_still``: True on the channels that never move. A still channel is left unscaled (std 1)
    rather than blown up, and ``denormalize`` pins it to its constant.

    Sums run in float64 one take at a time, so memory does not grow with the corpus.
    """
    sums: dict[str, list[np.ndarray]] = {}
    counts: dict[str, int] = {}
    for path in files:
        with safe_open(path, framework="numpy") as file:
            for name in NORMALIZED:
                if name not in file.keys():  # noqa: SIM118 - safe_open has no __contains__
                    continue
                values = file.get_tensor(name).astype(np.float64)  # (T, ...)
                first, second = sums.setdefault(name, [0.0, 0.0])
                sums[name] = [first + values.sum(axis=0), second + np.square(values).sum(axis=0)]
                counts[name] = counts.get(name, 0) + len(values)
    statistics = {}
    for name, (first, second) in sums.items():
        mean = first / counts[name]
        std = np.sqrt(np.maximum(second / counts[name] - mean**2, 0.0))
        statistics[f"{name}_mean"] = mean.astype(np.float32)
        statistics[f"{name}_std"] = np.where(std < MIN_STD, 1.0, std).astype(np.float32)
        statistics[f"{name}_still"] = std < MIN_STD
    return statistics


def save_statistics(statistics: dict[str, np.ndarray], folder: Path) -> None:
    atomic_save_arrays(folder / NORMALIZER, statistics)


def load_statistics(folder: Path) -> dict[str, np.ndarray]:
    return load_file(folder / NORMALIZER)


def normalize(values: np.ndarray, statistics: dict[str, np.ndarray], name: str) -> np.ndarray:
    """(values - mean) / std per channel, as float32."""
    return ((values - statistics[f"{name}_mean"]) / statistics[f"{name}_std"]).astype(np.float32)


def denormalize(values: np.ndarray, statistics: dict[str, np.ndarray], name: str) -> np.ndarray:
    """values * std + mean per channel; a channel that never moved in training is its constant.

    A model's output on a still channel is all error (the data there are 0), and unscaled: pinning it
    keeps that error from shaking the joint. Statistics from before ``{name}_still`` pin nothing.
    """
    raw = values * statistics[f"{name}_std"] + statistics[f"{name}_mean"]
    still = statistics.get(f"{name}_still")
    return raw if still is None else np.where(still, statistics[f"{name}_mean"], raw)
