"""Retargeting: a motion moved onto another rig by matching joint names and following bone directions.

Both skeletons are named onto the canonical SMPL-X joints (:mod:`ohgesture.export.presets`): first by the
preset whose names fit best, then by normalised names (no namespace, case or punctuation) for the rest.
Each mapped target joint j takes the source joint's world rotation, corrected twice:

1. for the rest poses, ``A_j``: the smallest turn taking the target's rest bone direction (j to the next
   joint both rigs have along the limb) onto the source's, so a T-pose arm drives an A-pose arm and an
   arm raised 90 degrees on the source is raised 90 degrees on the target;
2. per frame, the smallest turn taking the predicted bone direction onto the source's actual one (they
   differ where the source has joints between the two that the target lacks, such as a fourth spine).

Joints without a next joint (head, finger tips, a hand on a rig without fingers) keep the correction of
their nearest mapped ancestor; unmapped target joints keep their rest pose relative to their parent. The
root's trajectory is the source hips' displacement scaled by the ratio of the two hip heights.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ohgesture.errors import InputFileError, OhgestureError
from ohgesture.export.presets import FINGER_JOINTS, NAMES, PRESET_UNITS, PRESETS
from ohgesture.motion.kinematics import forward_kinematics
from ohgesture.motion.motion import Motion
from ohgesture.motion.rotations import matrix_to_quat
from ohgesture.motion.skeleton import Skeleton
from ohgesture.motion.smplx import SMPLX_JOINT_NAMES, SMPLX_PARENTS, smplx_skeleton
from ohgesture.motion.subsets import rest_positions, subset_skeleton

RIG_SUFFIXES = (".bvh", ".glb", ".gltf")
# Along which child a joint's bone points, where it has several (the spine, not a hip; the middle finger).
_PRIMARY_CHILD = {"pelvis": "spine1", "spine3": "neck", "left_wrist": "left_middle1",
                  "right_wrist": "right_middle1", "head": None}
_CHILDREN = {name: [child for child, parent in zip(SMPLX_JOINT_NAMES, SMPLX_PARENTS, strict=True)
                    if parent >= 0 and SMPLX_JOINT_NAMES[parent] == name] for name in SMPLX_JOINT_NAMES}


@dataclass(frozen=True)
class Rig:
    """A target skeleton (identity rest rotations, as BVH) and the name it goes by in messages."""

    name: str
    skeleton: Skeleton


def load_rig(spec: str | os.PathLike) -> Rig:
    """A preset (mixamo, vrm, smplx, beat, zeggs, bandai) or a rig file (BVH, GLB, glTF) by path."""
    text = str(spec)
    if text.lower() in PRESETS:
        return preset_rig(text.lower())
    path = Path(text)
    if path.suffix.lower() not in RIG_SUFFIXES:
        raise OhgestureError(f"unknown rig {text!r}: use a preset ({', '.join(PRESETS)}) or a rig file "
                             f"({', '.join(RIG_SUFFIXES)})")
    if not path.is_file():
        raise InputFileError(path, "file not found")
    if path.suffix.lower() == ".bvh":
        from ohgesture.motion.bvh import read_bvh

        return Rig(path.name, read_bvh(path).skeleton)
    from ohgesture.export.gltf_reader import read_gltf

    return Rig(path.name, read_gltf(path).skeleton)


def preset_rig(preset: str) -> Rig:
    """The stand-in rig of a preset: the neutral SMPL-X T-pose under the preset's names and units."""
    names = NAMES[preset]
    body = subset_skeleton(smplx_skeleton(), [name for name in SMPLX_JOINT_NAMES if name in names])
    scale = 1.0 / PRESET_UNITS[preset]
    skeleton = Skeleton([names[name] for name in body.names], body.parents, body.offsets * scale)
    return Rig(preset, skeleton)


def _normalised(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.rsplit(":", 1)[-1].lower())


def _aliases() -> dict[str, str]:
    """Normalised name -> canonical, for the names every convention agrees on (ambiguous ones left out)."""
    seen: dict[str, set[str]] = {}
    for table in NAMES.values():
        for canonical, name in table.items():
            seen.setdefault(_normalised(name), set()).add(canonical)
    return {alias: next(iter(found)) for alias, found in seen.items() if len(found) == 1}


def match_joints(skeleton: Skeleton) -> dict[str, int]:
    """Canonical joint name -> joint index of ``skeleton``, for the joints whose names are recognised."""
    bare = [name.rsplit(":", 1)[-1] for name in skeleton.names]
    best = max(PRESETS, key=lambda p: sum(n.rsplit(":", 1)[-1] in bare for n in NAMES[p].values()))
    by_name = {n.rsplit(":", 1)[-1]: canonical for canonical, n in NAMES[best].items()}
    found = {by_name[name]: j for j, name in enumerate(bare) if name in by_name}
    aliases = _aliases()
    for j, name in enumerate(skeleton.names):
        canonical = aliases.get(_normalised(name))
        if canonical is not None and canonical not in found and j not in found.values():
            found[canonical] = j
    return found


def _looked_for() -> str:
    return "; ".join(f"{preset}: {', '.join(list(NAMES[preset].values())[:4])}, ..." for preset in PRESETS)


def retarget(motion: Motion, rig: Rig, report: Callable[[str], None] | None = print) -> Motion:
    """``motion`` on ``rig``'s skeleton (its units, its rest pose), at the same frame rate.

    report: called with a line saying what matched and what did not (``None``: silent)
    """
    source, target = motion.skeleton, rig.skeleton
    target_joints = match_joints(target)
    if len(target_joints) < 2:
        raise OhgestureError(f"{rig.name}: no joint names recognised among {', '.join(target.names[:5])}"
                             f"{', ...' if target.num_joints > 5 else ''}; looked for {_looked_for()}")
    source_joints = match_joints(source)
    common = [c for c in SMPLX_JOINT_NAMES if c in target_joints and c in source_joints]
    if not common:
        raise OhgestureError(f"{rig.name}: no joint in common with the motion's skeleton")
    if report is not None:
        for line in _report(rig, source, target, source_joints, target_joints, common):
            report(line)
    pairs = {target_joints[c]: (c, source_joints[c]) for c in common}
    rotations = _target_rotations(motion, target, pairs, source_joints, target_joints)  # (T, J, 3, 3)
    root = _root_trajectory(motion, target, rotations, source_joints, target_joints, common)
    return Motion(target, matrix_to_quat(_local(target.parents, rotations)), root, motion.fps)


def _report(rig: Rig, source: Skeleton, target: Skeleton, source_joints: dict[str, int],
            target_joints: dict[str, int], common: list[str]) -> list[str]:
    lines = [f"retarget onto {rig.name}: {len(common)} joints matched"]
    mapped = {target_joints[c] for c in common}
    unmapped = [target.names[j] for j in range(target.num_joints) if j not in mapped]
    if unmapped:
        lines.append(f"  rig joints kept at rest ({len(unmapped)}): {', '.join(unmapped)}")
    dropped = [c for c in source_joints if c not in target_joints]
    fingers = [c for c in dropped if c in FINGER_JOINTS]
    if fingers:
        lines.append(f"  the rig has no fingers: dropping the motion's {len(fingers)} finger joints")
    others = [source.names[source_joints[c]] for c in dropped if c not in FINGER_JOINTS]
    if others:
        lines.append(f"  the rig lacks ({len(others)}): {', '.join(others)}")
    return lines


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotations taking directions ``a`` onto ``b``, (..., 3) -> (..., 3, 3).

    Rodrigues' formula ``R = I + [v]x + [v]x^2 / (1 + c)`` with ``v = a x b``, ``c = a . b``; opposite
    directions turn half a turn about an axis perpendicular to ``a``.
    """
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    a, b = np.broadcast_arrays(a, b)
    v = np.cross(a, b)
    c = np.sum(a * b, axis=-1)
    cross = np.zeros((*v.shape[:-1], 3, 3))
    cross[..., 0, 1], cross[..., 0, 2], cross[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    cross = cross - np.swapaxes(cross, -1, -2)
    opposite = c < -1 + 1e-9
    out = np.eye(3) + cross + cross @ cross / np.where(opposite, 1.0, 1.0 + c)[..., None, None]
    if np.any(opposite):
        helper = np.where(np.abs(a[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
        axis = np.cross(a, helper)
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        half_turn = 2 * axis[..., :, None] * axis[..., None, :] - np.eye(3)
        out = np.where(opposite[..., None, None], half_turn, out)
    return out


def _next_common(canonical: str, source_joints: dict[str, int], target_joints: dict[str, int]) -> str | None:
    """The first joint below ``canonical`` along its limb that both rigs have, or None."""
    current = canonical
    while True:
        below = _CHILDREN[current]
        if current in _PRIMARY_CHILD:
            below = [_PRIMARY_CHILD[current]] if _PRIMARY_CHILD[current] else []
        if len(below) != 1:
            return None
        current = below[0]
        if current in source_joints and current in target_joints:
            return current


def _target_rotations(motion: Motion, target: Skeleton, pairs: dict[int, tuple[str, int]],
                      source_joints: dict[str, int], target_joints: dict[str, int]) -> np.ndarray:
    """World rotation of every target joint in every frame, (T, J, 3, 3)."""
    source_rot, source_pos = forward_kinematics(motion.skeleton.parents, motion.rotations,
                                                motion.local_translations())  # (T, Js, 3, 3), (T, Js, 3)
    source_rest, target_rest = rest_positions(motion.skeleton), rest_positions(target)
    frames = motion.num_frames
    world = np.empty((frames, target.num_joints, 3, 3))
    correction = np.tile(np.eye(3), (target.num_joints, 1, 1))  # A_j
    for j in range(target.num_joints):
        parent = target.parents[j]
        if j not in pairs:
            world[:, j] = world[:, parent] if parent >= 0 else np.eye(3)
            correction[j] = correction[parent] if parent >= 0 else np.eye(3)
            continue
        canonical, s = pairs[j]
        child = _next_common(canonical, source_joints, target_joints)
        if child is None:
            correction[j] = correction[parent] if parent >= 0 else np.eye(3)
            world[:, j] = source_rot[:, s] @ correction[j]
            continue
        target_bone = target_rest[target_joints[child]] - target_rest[j]
        source_bone = source_rest[source_joints[child]] - source_rest[s]
        correction[j] = rotation_between(target_bone, source_bone)
        turned = source_rot[:, s] @ correction[j]  # (T, 3, 3)
        actual = source_pos[:, source_joints[child]] - source_pos[:, s]  # (T, 3)
        world[:, j] = rotation_between(turned @ target_bone, actual) @ turned
    return world


def _local(parents: np.ndarray, world: np.ndarray) -> np.ndarray:
    """Local rotations from world ones: ``r_j = R_parent^T R_j``, (T, J, 3, 3)."""
    parent_world = np.where((parents >= 0)[None, :, None, None], world[:, np.maximum(parents, 0)], np.eye(3))
    return np.swapaxes(parent_world, -1, -2) @ world


def _root_trajectory(motion: Motion, target: Skeleton, world: np.ndarray, source_joints: dict[str, int],
                     target_joints: dict[str, int], common: list[str]) -> np.ndarray:
    """Root positions putting the target's hips at the source hips' displacement times the hip-height
    ratio, (T, 3)."""
    hips = "pelvis" if "pelvis" in common else common[0]
    s, t = source_joints[hips], target_joints[hips]
    source_rest, target_rest = rest_positions(motion.skeleton), rest_positions(target)
    source_height = source_rest[s, 1] - source_rest[:, 1].min()
    target_height = target_rest[t, 1] - target_rest[:, 1].min()
    if source_height > 1e-3 * np.ptp(source_rest, axis=0).max() and target_height > 0:
        ratio = target_height / source_height
    else:  # an upper body standing on its hips: compare whole sizes instead
        ratio = np.ptp(target_rest, axis=0).max() / np.ptp(source_rest, axis=0).max()
    source_hips = motion.global_positions()[:, s]  # (T, 3)
    wanted = target_rest[t] + ratio * (source_hips - source_rest[s])
    local = matrix_to_quat(_local(target.parents, world))
    at_origin = Motion(target, local, np.zeros((motion.num_frames, 3)), motion.fps).global_positions()
    return wanted - at_origin[:, t]
