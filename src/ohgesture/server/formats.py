"""A generated Motion as the bytes of a file: BVH, NPZ, JSON or GLB, the same content ``ohgesture
generate`` writes for the same inputs and seed (BVH and GLB byte for byte; NPZ the same arrays)."""

from __future__ import annotations

import json

from ohgesture.export.formats import npz_bytes
from ohgesture.motion.bvh import bvh_text
from ohgesture.motion.motion import Motion

MEDIA_TYPES = {
    "bvh": "text/plain; charset=utf-8",
    "npz": "application/octet-stream",
    "json": "application/json",
    "glb": "model/gltf-binary",
}
FORMATS = tuple(MEDIA_TYPES)


def frames_payload(motion: Motion) -> dict[str, list]:
    """Root positions (K, 3) and local rotations (K, J, 4) as w, x, y, z in BVH joint order: the values
    ``write_bvh`` writes (as Euler angles), at full precision."""
    motion = motion.in_file_order()
    return {"root": motion.root_positions.tolist(), "rotations": motion.rotations.tolist()}


def motion_json(motion: Motion) -> dict:
    """The whole motion: what a stream's motion messages carry, with the joint names and frame rate."""
    motion = motion.in_file_order()
    return {"fps": motion.fps, "frames": motion.num_frames, "joints": motion.skeleton.names,
            **frames_payload(motion)}


def glb_bytes(motion: Motion) -> bytes:
    """What ``write_gltf`` writes with its defaults: the skinned mannequin, units told from the skeleton."""
    from ohgesture.export.gltf_writer import gltf_bytes
    from ohgesture.export.units import metres_per_unit

    return gltf_bytes(motion.in_file_order(), metres_per_unit(motion.skeleton, None), mesh=True)


def encode(motion: Motion, file_format: str) -> bytes:
    """The file's bytes in ``file_format`` (one of :data:`FORMATS`)."""
    if file_format == "bvh":
        return bvh_text(motion).encode("utf-8")
    if file_format == "npz":
        return npz_bytes(motion)
    if file_format == "glb":
        return glb_bytes(motion)
    return json.dumps(motion_json(motion), separators=(",", ":")).encode("utf-8")
