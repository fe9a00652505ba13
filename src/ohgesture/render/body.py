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
    trajectory = _trajectory_root(skeleton)
    bones, radii = [], []
    for parent, end, offset in _bone_ends(skeleton):
        length = float(np.linalg.norm(offset))
        if parent in (head, trajectory) or length < 1e-4 * extent:
            continue  # inside the head sphere, a root on the floor under the hips, or no bone at all
        kind = part(skeleton.names[parent])
        if kind in _RADIUS:
            radius = _RADIUS[kind] * extent
        else:
            radius = float(np.clip(0.2 * length, _LIMB_RADIUS[0] * extent, _LIMB_RADIUS[1] * extent))
        bones.append((parent, end))
        radii.append(min(radius, 0.5 * length) if kind == "finger" else radius)
    return Body(np.array(bones, dtype=np.int64).reshape(-1, 2), np.array(radii), head,
                HEAD_RADIUS * extent, _head_offset(skeleton, head, extent))


def _trajectory_root(skeleton: Skeleton) -> int:
    """0 when the root is a trajectory node on the floor whose one child is the hips (Bandai's
    ``joint_Root``, engines' ``Root``): no body part joins them. -1 otherwise."""
    children = skeleton.children(0) if skeleton.num_joints else []
    hips = len(children) == 1 and re.search(r"hips|pelvis", skeleton.names[children[0]], re.IGNORECASE)
    return 0 if hips else -1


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


def body_points(skeleton: Skeleton, parts: Body, rotations: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """The points a mannequin is drawn from beyond the joints: End Sites then the head's centre, (T, E, 3).

    rotations: global (T, J, 3, 3); positions: (T, J, 3). Bone ends ``-1 - j`` index the End Site of
    joint j; :func:`bone_indices` turns them into rows of ``concat(positions, body_points)``.
    """
    sites = end_site_positions(skeleton, rotations, positions)[:, sorted(skeleton.end_sites)]
    if parts.head < 0:
        return sites
    head = positions[:, parts.head] + rotations[:, parts.head] @ parts.head_offset
    return np.concatenate([sites, head[:, None]], axis=1)


def bone_indices(skeleton: Skeleton, parts: Body) -> np.ndarray:
    """(B, 2) rows of ``concat(joint positions, body_points)`` at each bone's two ends."""
    site_row = {joint: skeleton.num_joints + i for i, joint in enumerate(sorted(skeleton.end_sites))}
    ends = [int(end) if end >= 0 else site_row[-1 - int(end)] for end in parts.bones[:, 1]]
    return np.stack([parts.bones[:, 0], np.array(ends, dtype=np.int64)], axis=1).reshape(-1, 2)


def head_index(skeleton: Skeleton, parts: Body) -> int:
    """Row of the head's centre in ``concat(joint positions, body_points)``, or -1."""
    return skeleton.num_joints + len(skeleton.end_sites) if parts.head >= 0 else -1


@dataclass(frozen=True)
class BodyDrawing:
    """What a renderer draws a mannequin from, frame by frame.

    points: (T, J + E, 3) joint positions, then End Sites and the head's centre
    bones:  (B, 2) rows of ``points`` at each bone's ends; radii: (B,); sides: (B,) -1, 0 or +1
    head:   row of the head's centre in ``points``, or -1; head_radius: its radius
    """

    points: np.ndarray
    bones: np.ndarray
    radii: np.ndarray
    sides: np.ndarray
    head: int
    head_radius: float


def body_drawing(motion) -> BodyDrawing:
    """The mannequin of ``motion`` in every frame (``motion``: a :class:`~ohgesture.motion.motion.Motion`)."""
    from ohgesture.motion.kinematics import forward_kinematics
    from ohgesture.render.scene import joint_side

    skeleton = motion.skeleton
    parts = body(skeleton)
    rotations, positions = forward_kinematics(skeleton.parents, motion.rotations, motion.local_translations())
    points = np.concatenate([positions, body_points(skeleton, parts, rotations, positions)], axis=1)
    sides = np.array([joint_side(skeleton.names[joint]) for joint in parts.bones[:, 0]], dtype=np.int64)
    return BodyDrawing(points, bone_indices(skeleton, parts), parts.radii, sides, head_index(skeleton, parts),
                       parts.head_radius)
