"""A procedural mannequin for a skeleton: a capsule per bone and a sphere for the head (trimesh).

Each vertex is skinned rigidly to one joint (the joint its bone hangs from), so the body moves with the
skeleton in any engine without weight painting. Proportions come from :func:`ohgesture.render.body.body`,
which the video and the web viewer draw too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from ohgesture.motion.skeleton import Skeleton
from ohgesture.motion.subsets import rest_positions
from ohgesture.render.body import body
from ohgesture.render.scene import joint_side

SIDE_COLOURS = {0: (0.62, 0.62, 0.6), 1: (0.27, 0.49, 0.78), -1: (0.82, 0.35, 0.4)}  # centre, left, right
"""Linear RGB vertex colours: the left side blue and the right side red, as in the video and viewer."""
_CAPSULE_COUNT = (10, 8)
_HEAD_SUBDIVISIONS = 2


@dataclass(frozen=True)
class MannequinMesh:
    """Triangles in the rest (bind) pose, in the skeleton's units scaled by ``scale``.

    positions: (V, 3) float32; normals: (V, 3) float32 unit; colours: (V, 3) float32 linear RGB
    joints:    (V,) the one joint each vertex follows; indices: (F * 3,) triangle corners
    """

    positions: np.ndarray
    normals: np.ndarray
    colours: np.ndarray
    joints: np.ndarray
    indices: np.ndarray


def mannequin(skeleton: Skeleton, scale: float = 1.0) -> MannequinMesh:
    """The mannequin of ``skeleton`` in its rest pose, every length multiplied by ``scale``."""
    parts = body(skeleton)
    rest = rest_positions(skeleton) * scale  # (J, 3); rest rotations are the identity
    pieces: list[tuple[trimesh.Trimesh, int]] = []
    for (joint, end), radius in zip(parts.bones, parts.radii, strict=True):
        start = rest[joint]
        stop = rest[end] if end >= 0 else start + skeleton.end_sites[-1 - end] * scale
        pieces.append((_capsule(start, stop, radius * scale), int(joint)))
    if parts.head >= 0:
        sphere = trimesh.creation.icosphere(subdivisions=_HEAD_SUBDIVISIONS, radius=parts.head_radius * scale)
        sphere.apply_translation(rest[parts.head] + parts.head_offset * scale)
        pieces.append((sphere, parts.head))
    return _merge(pieces, [joint_side(name) for name in skeleton.names])


def _capsule(start: np.ndarray, stop: np.ndarray, radius: float) -> trimesh.Trimesh:
    """A capsule whose two hemisphere centres are ``start`` and ``stop``."""
    axis = stop - start
    length = float(np.linalg.norm(axis))
    capsule = trimesh.creation.capsule(height=length, radius=radius, count=list(_CAPSULE_COUNT))  # along Z
    transform = trimesh.geometry.align_vectors([0.0, 0.0, 1.0], axis / length)
    transform[:3, 3] = (start + stop) / 2
    capsule.apply_transform(transform)
    return capsule


def _merge(pieces: list[tuple[trimesh.Trimesh, int]], sides: list[int]) -> MannequinMesh:
    positions, normals, joints, colours, indices = [], [], [], [], []
    first = 0
    for mesh, joint in pieces:
        count = len(mesh.vertices)
        positions.append(mesh.vertices)
        normals.append(mesh.vertex_normals)
        joints.append(np.full(count, joint))
        colours.append(np.tile(SIDE_COLOURS[sides[joint]], (count, 1)))
        indices.append(mesh.faces.ravel() + first)
        first += count
    return MannequinMesh(np.concatenate(positions).astype(np.float32),
                         _unit(np.concatenate(normals)).astype(np.float32),
                         np.concatenate(colours).astype(np.float32), np.concatenate(joints),
                         np.concatenate(indices))


def _unit(vectors: np.ndarray) -> np.ndarray:
    return vectors / np.linalg.norm(vectors, axis=-1, keepdims=True)
