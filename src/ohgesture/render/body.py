"""The mannequin: which bones a body is made of and how thick each is, shared by every renderer.

The glTF mesh (capsules and a head sphere), the video and the web viewer (thick round-capped strokes
and a disc for the head) all draw the same body from these numbers. Thickness follows the part a bone
belongs to, told by its parent joint's name in any of the corpora's conventions (ZEGGS, BEAT, Bandai,
SMPL-X, Mixamo); sizes are fractions of the skeleton's rest extent, so any unit works.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from ohgesture.motion.skeleton import Skeleton
from ohgesture.motion.subsets import rest_positions

_FINGER = re.compile(r"thumb|index|middle|ring|pinky|little|finger|hand_?[a-z]?\d", re.IGNORECASE)
_HAND = re.compile(r"hand|wrist", re.IGNORECASE)
_TORSO = re.compile(r"spine|chest|hips|pelvis|torso|abdomen|waist|^root$", re.IGNORECASE)
_NECK = re.compile(r"neck", re.IGNORECASE)
_COLLAR = re.compile(r"shoulder|clavicle|collar", re.IGNORECASE)
_HEAD = re.compile(r"(^|[:_])head$", re.IGNORECASE)

# Radii as fractions of the rest extent (about the body's height): a 1.7 m body gets a 10 cm torso.
_RADIUS = {"torso": 0.06, "neck": 0.025, "collar": 0.03, "hand": 0.012, "finger": 0.005}
_LIMB_RADIUS = (0.012, 0.04)  # limbs: a fifth of the bone's length, within these bounds
HEAD_RADIUS = 0.065


@dataclass(frozen=True)
class Body:
    """The mannequin of a skeleton, in its file units.

    bones:  (B, 2) (parent joint, end) pairs; ``end`` is a joint index, or ``-1 - j`` for joint j's End Site
    radii:  (B,) capsule radius of each bone
    head:   index of the head joint, or -1 when the skeleton has none
    head_radius: radius of the head sphere
    head_offset: (3,) the head sphere's centre in the head joint's frame
    """

    bones: np.ndarray
    radii: np.ndarray
    head: int
    head_radius: float
    head_offset: np.ndarray


def part(name: str) -> str:
    """The body part a joint's bones belong to: finger, hand, collar, neck, torso or limb."""
    bare = name.rsplit(":", 1)[-1]
    for label, pattern in (("finger", _FINGER), ("hand", _HAND), ("collar", _COLLAR), ("neck", _NECK),
                           ("torso", _TORSO)):
        if pattern.search(bare):
            return label
    return "limb"


def head_joint(skeleton: Skeleton) -> int:
    return next((j for j, name in enumerate(skeleton.names) if _HEAD.search(name)), -1)


def body(skeleton: Skeleton) -> Body:
    """The bones, their radii and the head of ``skeleton``'s mannequin."""
    extent = max(float(np.ptp(rest_positions(skeleton), axis=0).max()), 1e-9)
    head = head_joint(skeleton)
    bones, radii = [], []
    for parent, end, offset in _bone_ends(skeleton):
        length = float(np.linalg.norm(offset))
        if parent == head or length < 1e-4 * extent:
            continue  # inside the head sphere, or no bone at all
        kind = part(skeleton.names[parent])
        if kind in _RADIUS:
            radius = _RADIUS[kind] * extent
        else:
            radius = float(np.clip(0.2 * length, _LIMB_RADIUS[0] * extent, _LIMB_RADIUS[1] * extent))
        bones.append((parent, end))
        radii.append(min(radius, 0.5 * length) if kind == "finger" else radius)
    return Body(np.array(bones, dtype=np.int64).reshape(-1, 2), np.array(radii), head,
                HEAD_RADIUS * extent, _head_offset(skeleton, head, extent))


def _bone_ends(skeleton: Skeleton) -> list[tuple[int, int, np.ndarray]]:
    """(parent, end, offset) of every bone: joint to child joint, and joint to its End Site."""
    ends = [(int(p), j, skeleton.offsets[j]) for j, p in enumerate(skeleton.parents) if p >= 0]
    return ends + [(j, -1 - j, site) for j, site in sorted(skeleton.end_sites.items())]


def _head_offset(skeleton: Skeleton, head: int, extent: float) -> np.ndarray:
    """Centre of the head sphere in the head joint's frame: halfway along the head's own bone, or
    (no such bone) a little further along the neck's direction."""
    if head < 0:
        return np.zeros(3)
    neck = skeleton.offsets[head]
    up = neck / np.linalg.norm(neck) if np.linalg.norm(neck) > 0 else np.array([0.0, 1.0, 0.0])
    along = [offset for parent, _, offset in _bone_ends(skeleton)
             if parent == head and offset @ up > max(0.04 * extent, 0.7 * np.linalg.norm(offset))]
    if along:
        longest = max(along, key=np.linalg.norm)
        return 0.5 * min(1.0, 0.2 * extent / float(np.linalg.norm(longest))) * longest
    return 0.06 * extent * up


def end_site_positions(skeleton: Skeleton, global_rotations: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """World position of every joint's End Site, (..., J, 3); joints without one give their own position.

    global_rotations: (..., J, 3, 3); positions: (..., J, 3)
    """
    local = np.zeros((skeleton.num_joints, 3))
    for joint, site in skeleton.end_sites.items():
        local[joint] = site
    return positions + np.einsum("...jab,jb->...ja", global_rotations, local)


def bone_points(bones: np.ndarray, positions: np.ndarray, end_points: np.ndarray) -> np.ndarray:
    """Both ends of every bone, (..., B, 2, 3), from joint positions (..., J, 3) and End Site points."""
    table = np.concatenate([positions, end_points], axis=-2)  # joints, then End Sites by joint index
    joints = positions.shape[-2]
    start = bones[:, 0]
    end = np.where(bones[:, 1] >= 0, bones[:, 1], joints + (-1 - bones[:, 1]))
    return np.stack([table[..., start, :], table[..., end, :]], axis=-2)
