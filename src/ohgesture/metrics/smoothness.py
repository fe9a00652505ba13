"""Smoothness: the mean acceleration and mean jerk of joint positions, as the GENEA challenge's numerical
evaluation reports them beside FGD (Kucherenko et al. 2021, "A large, crowdsourced evaluation of gesture
generation systems on common data"). Jitter shows as acceleration and jerk far above the true motion's
at the same frame rate, so the headline number is the ratio to the ground truth (:func:`smoothness_ratio`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ohgesture.metrics.errors import MetricError, finite_array, select_joints


def joint_derivative(positions, fps: float, order: int) -> np.ndarray:
    """Magnitude of the ``order``-th finite difference of each joint's position, scaled to per second:
    ``|| diff^n x_t || * fps^n``, (T - n, J) from positions (T, J, 3).

    The GENEA evaluation takes ``numpy.diff(positions, n)`` (backward differences, no central scheme,
    so the values are not smoothed), its per-joint Euclidean norm, and reports it per frame^n. Here it is
    multiplied by ``fps^n``, so the units are per second^n and motions at different frame rates compare
    (divide by ``fps^n`` to get GENEA's numbers). A finite difference of a sampled polynomial of degree n
    is exact: ``diff^n`` of ``a t^n`` at ``fps`` is ``a n! / fps^n``.
    """
    array = finite_array("positions", positions, ndim=3)
    if order < 1:
        raise MetricError(f"the derivative order must be at least 1, not {order}")
    if len(array) <= order:
        raise MetricError(f"a derivative of order {order} needs at least {order + 1} frames, "
                          f"not {len(array)}")
    if fps <= 0:
        raise MetricError(f"fps must be positive, not {fps}")
    return np.linalg.norm(np.diff(array, n=order, axis=0), axis=-1) * float(fps) ** order


def acceleration_per_joint(positions, fps: float) -> np.ndarray:
    """Mean acceleration of each joint over the frames (units / s^2), (J,)."""
    return joint_derivative(positions, fps, 2).mean(axis=0)


def jerk_per_joint(positions, fps: float) -> np.ndarray:
    """Mean jerk of each joint over the frames (units / s^3), (J,)."""
    return joint_derivative(positions, fps, 3).mean(axis=0)


def mean_acceleration(positions, fps: float, joints: Sequence[int] | None = None) -> float:
    """Mean acceleration over frames and ``joints`` (all when None), units / s^2: GENEA's overall value
    (the mean over joints of the per-joint means)."""
    return float(acceleration_per_joint(positions, fps)[select_joints(joints, np.shape(positions)[1])].mean())


def mean_jerk(positions, fps: float, joints: Sequence[int] | None = None) -> float:
    """Mean jerk over frames and ``joints`` (all when None), units / s^3."""
    return float(jerk_per_joint(positions, fps)[select_joints(joints, np.shape(positions)[1])].mean())


def smoothness_ratio(generated: float, reference: float) -> float:
    """``generated / reference``: 1 moves as smoothly as the reference, 2.4 is 2.4 times as jerky."""
    if not reference > 0:
        raise MetricError(f"the reference value {reference} must be positive to compare against")
    return float(generated) / float(reference)


def smoothness_scores(generated: Sequence, real: Sequence, fps: float) -> dict[str, float]:
    """Mean acceleration and jerk of the ``generated`` takes' joint positions (T, J, 3) each, over all
    their frames and joints, and their ratios to those of the ``real`` takes (the same speech's true
    motion): the report's rows ``mean_acceleration``, ``mean_jerk``, ``acceleration_ratio``,
    ``jerk_ratio``. Takes weigh by their frames."""
    scores = {}
    for name, order in (("acceleration", 2), ("jerk", 3)):
        value = _pooled_mean(generated, fps, order)
        scores[f"mean_{name}"] = value
        scores[f"{name}_ratio"] = smoothness_ratio(value, _pooled_mean(real, fps, order))
    return scores


def _pooled_mean(takes: Sequence, fps: float, order: int) -> float:
    if not takes:
        raise MetricError("no takes to measure")
    return float(np.concatenate([joint_derivative(p, fps, order) for p in takes]).mean())
