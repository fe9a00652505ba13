"""The one error type of the metrics, and the input checks every metric shares."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ohgesture.errors import OhgestureError


class MetricError(OhgestureError, ValueError):
    """Input a metric cannot be computed on: too few samples, mismatched shapes, NaN or infinity."""


def finite_array(name: str, values, ndim: int | tuple[int, ...]) -> np.ndarray:
    """``values`` as a float64 array; a :class:`MetricError` naming ``name`` when its number of
    dimensions is not (one of) ``ndim`` or when it holds NaN or infinity."""
    array = np.asarray(values, dtype=np.float64)
    allowed = (ndim,) if isinstance(ndim, int) else ndim
    if array.ndim not in allowed:
        raise MetricError(f"{name} must have {' or '.join(map(str, allowed))} dimensions, "
                          f"not shape {array.shape}")
    bad = array.size - int(np.isfinite(array).sum())
    if bad:
        raise MetricError(f"{name} has {bad} NaN or infinite values")
    return array


def same_shape(first_name: str, first: np.ndarray, second_name: str, second: np.ndarray) -> None:
    """A :class:`MetricError` when two arrays compared element by element differ in shape."""
    if first.shape != second.shape:
        raise MetricError(f"{first_name} {first.shape} and {second_name} {second.shape} differ in shape")


def select_joints(joints: Sequence[int] | None, count: int) -> list[int]:
    """The joint indices a metric averages over: all ``count`` joints for None, else ``joints`` checked."""
    if joints is None:
        return list(range(count))
    chosen = [int(j) for j in joints]
    if not chosen or any(not -count <= j < count for j in chosen):
        raise MetricError(f"joint indices {chosen} do not select from {count} joints")
    return chosen
