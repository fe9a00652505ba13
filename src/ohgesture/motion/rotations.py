"""Rotation conversions for numpy arrays (scipy) and torch tensors (roma), under one set of names.

Every function takes arrays of any leading shape and dispatches on the type of its first argument: a
``torch.Tensor`` goes through roma (differentiable, batched, on any device), anything else through
``scipy.spatial.transform.Rotation``. Conventions used throughout ohgesture:

- quaternions are unit, scalar first: ``(..., 4) = (w, x, y, z)``;
- Euler angles are in degrees, in the order the axes are named, intrinsic (uppercase ``"ZYX"``: the BVH
  meaning of ``Zrotation Yrotation Xrotation``, i.e. ``R = Rz @ Ry @ Rx``);
- the continuous 6D form (Zhou et al., CVPR 2019) is the first two columns of the matrix,
  ``(..., 6) = (r00, r10, r20, r01, r11, r21)``, mapped back by Gram-Schmidt.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial.transform import Rotation

# roma and torch are imported in the tensor branches only: numpy callers (reading a BVH file) need
# neither, and torch takes a second to import.


def _is_torch(x) -> bool:
    """Whether ``x`` is a ``torch.Tensor`` (or a subclass), told from its class so as not to load torch."""
    return any(cls.__module__ == "torch" and cls.__name__ == "Tensor" for cls in type(x).__mro__)


def _scipy(quats: np.ndarray) -> Rotation:
    return Rotation.from_quat(np.asarray(quats, dtype=np.float64).reshape(-1, 4), scalar_first=True)


def _wxyz(rotation: Rotation, shape: tuple[int, ...]) -> np.ndarray:
    return rotation.as_quat(scalar_first=True).reshape(*shape, 4)


def _check_order(order: str) -> str:
    if not 1 <= len(order) <= 3 or not set(order) <= set("XYZ"):
        raise ValueError(f"Euler order must be one to three of X, Y, Z (intrinsic), not {order!r}")
    return order


def euler_to_quat(angles, order: str, degrees: bool = True):
    """(..., K) intrinsic Euler angles about the K axes of ``order`` -> (..., 4) quaternions."""
    order = _check_order(order)
    if _is_torch(angles):
        import roma

        return roma.quat_xyzw_to_wxyz(roma.euler_to_unitquat(order, angles, degrees=degrees))
    angles = np.asarray(angles, dtype=np.float64)
    rotation = Rotation.from_euler(order, angles.reshape(-1, len(order)), degrees=degrees)
    return _wxyz(rotation, angles.shape[:-1])


def quat_to_euler(quats, order: str, degrees: bool = True):
    """(..., 4) quaternions -> (..., 3) intrinsic Euler angles in ``order`` (three axes).

    At gimbal lock the split between the first and last angle is arbitrary; the rotation is exact.
    """
    if len(_check_order(order)) != 3:
        raise ValueError(f"converting to Euler angles needs three axes, not {order!r}")
    if _is_torch(quats):
        import roma

        return roma.unitquat_to_euler(order, roma.quat_wxyz_to_xyzw(quats), degrees=degrees)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Gimbal lock detected")
        angles = _scipy(quats).as_euler(order, degrees=degrees)
    return angles.reshape(*np.shape(quats)[:-1], 3)


def quat_to_matrix(quats):
    """(..., 4) -> (..., 3, 3)."""
    if _is_torch(quats):
        import roma

        return roma.unitquat_to_rotmat(roma.quat_wxyz_to_xyzw(quats))
    return _scipy(quats).as_matrix().reshape(*np.shape(quats)[:-1], 3, 3)


def matrix_to_quat(matrices):
    """(..., 3, 3) -> (..., 4), with w >= 0."""
    if _is_torch(matrices):
        import roma
        import torch

        quats = roma.quat_xyzw_to_wxyz(roma.rotmat_to_unitquat(matrices))
        return torch.where(quats[..., :1] < 0, -quats, quats)
    matrices = np.asarray(matrices, dtype=np.float64)
    rotation = Rotation.from_matrix(matrices.reshape(-1, 3, 3))
    return canonical_quat(_wxyz(rotation, matrices.shape[:-2]))


def matrix_to_sixd(matrices):
    """(..., 3, 3) -> (..., 6): the first two columns."""
    columns = matrices[..., :, :2]
    return columns.transpose(-1, -2).reshape(*columns.shape[:-2], 6) if _is_torch(matrices) else (
        np.swapaxes(columns, -1, -2).reshape(*columns.shape[:-2], 6))


def sixd_to_matrix(sixd):
    """(..., 6) -> (..., 3, 3) by Gram-Schmidt; any 6 numbers with independent halves give a rotation."""
    if _is_torch(sixd):
        import roma

        return roma.special_gramschmidt(sixd.reshape(*sixd.shape[:-1], 2, 3).transpose(-1, -2))
    sixd = np.asarray(sixd, dtype=np.float64)
    a, b = sixd[..., :3], sixd[..., 3:]
    x = a / np.linalg.norm(a, axis=-1, keepdims=True)
    y = b - np.sum(x * b, axis=-1, keepdims=True) * x
    y = y / np.linalg.norm(y, axis=-1, keepdims=True)
    return np.stack([x, y, np.cross(x, y)], axis=-1)


def quat_to_sixd(quats):
    return matrix_to_sixd(quat_to_matrix(quats))


def sixd_to_quat(sixd):
    return matrix_to_quat(sixd_to_matrix(sixd))


def axis_angle_to_quat(rotvecs):
    """(..., 3) rotation vectors (axis times angle in radians) -> (..., 4)."""
    if _is_torch(rotvecs):
        import roma

        return roma.quat_xyzw_to_wxyz(roma.rotvec_to_unitquat(rotvecs))
    rotvecs = np.asarray(rotvecs, dtype=np.float64)
    return _wxyz(Rotation.from_rotvec(rotvecs.reshape(-1, 3)), rotvecs.shape[:-1])


def quat_to_axis_angle(quats):
    """(..., 4) -> (..., 3) rotation vectors."""
    if _is_torch(quats):
        import roma

        return roma.unitquat_to_rotvec(roma.quat_wxyz_to_xyzw(quats))
    return _scipy(quats).as_rotvec().reshape(*np.shape(quats)[:-1], 3)


def quat_multiply(a, b):
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``), (..., 4)."""
    if _is_torch(a):
        import roma

        xyzw = roma.quat_product(roma.quat_wxyz_to_xyzw(a), roma.quat_wxyz_to_xyzw(b))
        return roma.quat_xyzw_to_wxyz(xyzw)
    a, b = np.broadcast_arrays(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))
    return _wxyz(_scipy(a) * _scipy(b), a.shape[:-1])


def quat_inverse(quats):
    """Conjugate of unit quaternions, (..., 4)."""
    sign = quats.new_tensor([1.0, -1.0, -1.0, -1.0]) if _is_torch(quats) else np.array([1.0, -1, -1, -1])
    return quats * sign


def canonical_quat(quats):
    """Flip quaternions to the hemisphere w >= 0 (q and -q are the same rotation)."""
    if _is_torch(quats):
        import torch

        return torch.where(quats[..., :1] < 0, -quats, quats)
    return np.where(quats[..., :1] < 0, -quats, quats)


def quat_slerp(q0, q1, weight):
    """Spherical interpolation from ``q0`` (weight 0) to ``q1`` (weight 1) along the shorter arc.

    ``q0``, ``q1``: (..., 4); ``weight``: broadcastable to (...,). Written with numpy here because scipy's
    Slerp interpolates one key sequence, not many independent pairs at once. The torch path is
    ``q0 * exp(weight * log(q0^-1 * q1))`` through roma's rotation vectors, because ``roma.unitquat_slerp``
    evaluates every weight against every pair (an outer product), not pair by pair.
    """
    if _is_torch(q0):
        import roma
        import torch

        weight = torch.as_tensor(weight, dtype=q0.dtype, device=q0.device)
        start, end = roma.quat_wxyz_to_xyzw(q0), roma.quat_wxyz_to_xyzw(q1)
        relative = roma.unitquat_to_rotvec(roma.quat_product(roma.quat_conjugation(start), end))  # (..., 3)
        step = roma.rotvec_to_unitquat(weight[..., None] * relative)
        return roma.quat_xyzw_to_wxyz(roma.quat_product(start, step))
    q0, q1 = np.asarray(q0, dtype=np.float64), np.asarray(q1, dtype=np.float64)
    weight = np.asarray(weight, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.clip(np.abs(dot), -1.0, 1.0)
    angle = np.arccos(dot)
    sin = np.sin(angle)
    near = sin < 1e-8
    safe_sin = np.where(near, 1.0, sin)
    w0 = np.where(near, 1.0 - weight, np.sin((1.0 - weight) * angle) / safe_sin)
    w1 = np.where(near, weight, np.sin(weight * angle) / safe_sin)
    out = w0 * q0 + w1 * q1
    return out / np.linalg.norm(out, axis=-1, keepdims=True)
