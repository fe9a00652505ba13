"""Zero-phase low-pass smoothing of a motion: the rotations in the quaternion log space around each
joint's mean rotation, the root (and any animated joint translation) as coordinates.

A Butterworth filter run forwards and backwards (``scipy.signal.filtfilt``) removes the jitter above the
cut-off without delaying the motion, so strokes stay on their syllables. Filtering rotation vectors
``log(q_ref^-1 q_t)`` rather than raw quaternion or 6D values keeps every frame a rotation and, for the
moderate arcs of gestures around the reference, follows the geodesic (slerp) between frames: a motion
that is a slerp between two rotations stays on that slerp's great circle. DiffuseStyleGesture's public
code smooths the raw 6D values instead, which leaves the rotation manifold.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ohgesture.errors import OhgestureError
from ohgesture.motion.motion import Motion

ORDER = 2
"""Butterworth order (per pass; the forward-backward filter has twice the roll-off, no phase shift)."""


def check_cutoff(cutoff_hz: float, fps: float) -> None:
    """An :class:`OhgestureError` unless ``0 < cutoff_hz < fps / 2`` (the Nyquist rate)."""
    if not 0 < cutoff_hz < fps / 2:
        raise OhgestureError(f"the smoothing cut-off must lie between 0 and {fps / 2:g} Hz (half the "
                             f"{fps:g} fps frame rate), not {cutoff_hz:g}")


def smooth_rotations(motion: Motion, cutoff_hz: float) -> Motion:
    """``motion`` low-passed at ``cutoff_hz`` (below the Nyquist rate ``fps / 2``), same frames."""
    check_cutoff(cutoff_hz, motion.fps)
    if motion.num_frames < 2:
        return motion
    from scipy.signal import butter, filtfilt  # here: scipy.signal costs 0.7 s of every start-up

    b, a = butter(ORDER, cutoff_hz / (motion.fps / 2))
    low_pass = lambda values: filtfilt(b, a, values, axis=0, padlen=min(3 * len(b), len(values) - 1))  # noqa: E731
    translations = motion.joint_translations
    return Motion(motion.skeleton, _filtered_rotations(motion.rotations, low_pass),
                  low_pass(motion.root_positions), motion.fps,
                  None if translations is None else low_pass(translations))


def _filtered_rotations(quats: np.ndarray, low_pass) -> np.ndarray:
    """Quaternions (T, J, 4), w first, filtered as rotation vectors relative to each joint's mean."""
    frames, joints = quats.shape[:2]
    rotations = Rotation.from_quat(quats.reshape(-1, 4), scalar_first=True)
    per_joint = [rotations[j::joints] for j in range(joints)]  # frames of joint j
    references = Rotation.concatenate([r.mean() for r in per_joint])  # (J,)
    relative = [references[j].inv() * per_joint[j] for j in range(joints)]
    vectors = np.stack([r.as_rotvec() for r in relative], axis=1)  # (T, J, 3)
    smoothed = low_pass(vectors)
    out = np.stack([(references[j] * Rotation.from_rotvec(smoothed[:, j])).as_quat(scalar_first=True)
                    for j in range(joints)], axis=1)
    return out.reshape(frames, joints, 4)
