"""Write a :class:`Motion` as binary glTF 2.0 (GLB) with pygltflib: a skinned skeleton and its animation.

The file holds one node per joint (its rest offset as the translation, the identity rotation: BVH's
rest pose), a child node per End Site, a skin whose inverse bind matrices undo the rest pose, and one
animation: a rotation channel per joint and a translation channel for the root (and for every joint
whose BVH animates its position, as Bandai's do), a key per frame, linearly interpolated. Lengths are
metres and the axes glTF's (Y up, the front facing +Z), which are already those of our BVH files.
With ``mesh=True`` a mannequin (see :mod:`ohgesture.export.mannequin`) is skinned to the joints, so any
glTF viewer shows a body.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pygltflib as gl

from ohgesture.atomic import atomic_write_bytes
from ohgesture.errors import InputFileError, OhgestureError
from ohgesture.export.mannequin import mannequin
from ohgesture.export.units import metres_per_unit
from ohgesture.motion.motion import Motion
from ohgesture.motion.subsets import rest_positions

END_SITE_EXTRA = "ohgesture_end_site"
"""Key in the ``extras`` of the nodes that stand for BVH End Sites (leaf markers, not joints)."""
GENERATOR = "ohgesture"


class _Buffer:
    """The GLB's binary chunk, built up one accessor at a time (each view 4-byte aligned)."""

    def __init__(self, gltf: gl.GLTF2):
        self.gltf = gltf
        self.chunks: list[bytes] = []
        self.length = 0

    def accessor(self, array: np.ndarray, kind: str, target: int | None = None, bounds: bool = False) -> int:
        """Store ``array`` (count, components) and return the index of its new accessor."""
        array = np.ascontiguousarray(array)
        component = {np.dtype(np.float32): gl.FLOAT, np.dtype(np.uint16): gl.UNSIGNED_SHORT,
                     np.dtype(np.uint32): gl.UNSIGNED_INT}[array.dtype]
        data = array.tobytes()
        self.gltf.bufferViews.append(gl.BufferView(buffer=0, byteOffset=self.length, byteLength=len(data),
                                                   target=target))
        padding = -len(data) % 4
        self.chunks.append(data + b"\0" * padding)
        self.length += len(data) + padding
        flat = array.reshape(len(array), -1)
        accessor = gl.Accessor(bufferView=len(self.gltf.bufferViews) - 1, componentType=component,
                               count=len(array), type=kind)
        if bounds:
            accessor.min = flat.min(axis=0).astype(float).tolist()
            accessor.max = flat.max(axis=0).astype(float).tolist()
        self.gltf.accessors.append(accessor)
        return len(self.gltf.accessors) - 1

    def close(self) -> None:
        self.gltf.buffers = [gl.Buffer(byteLength=self.length)]
        self.gltf.set_binary_blob(b"".join(self.chunks))


def write_gltf(motion: Motion, path: str | os.PathLike, mesh: bool = True, units: str | None = None) -> Path:
    """Write ``motion`` as a GLB file at ``path`` (atomically) and return the path.

    units: 'cm' or 'm', the unit of the motion's file; None tells it from the skeleton's size
           (:func:`ohgesture.export.units.metres_per_unit`)
    mesh:  add the skinned mannequin, so viewers show a body and not only bones
    """
    path = Path(path)
    if motion.num_frames == 0:
        raise OhgestureError("the motion has no frames: there is nothing to export")
    scale = metres_per_unit(motion.skeleton, units)
    data = gltf_bytes(motion.in_file_order(), scale, mesh)
    try:
        atomic_write_bytes(path, data)
    except OSError as error:
        raise InputFileError(path, f"cannot write the file ({error.strerror or error})") from None
    return path


def gltf_bytes(motion: Motion, scale: float, mesh: bool) -> bytes:
    """The GLB file of ``motion`` (joints in file order), every length multiplied by ``scale``."""
    gltf = gl.GLTF2(asset=gl.Asset(version="2.0", generator=GENERATOR), scene=0)
    buffer = _Buffer(gltf)
    joints = _add_joint_nodes(gltf, motion, scale)
    roots = [joints[0]]
    if mesh:
        roots.append(_add_mannequin(gltf, buffer, motion, scale, joints))
    gltf.scenes = [gl.Scene(name="take", nodes=roots)]
    _add_animation(gltf, buffer, motion, scale, joints)
    buffer.close()
    return b"".join(gltf.save_to_bytes())


def _add_joint_nodes(gltf: gl.GLTF2, motion: Motion, scale: float) -> list[int]:
    """A node per joint (translation: its rest offset) and per End Site; return the joints' node indices."""
    skeleton = motion.skeleton
    joints = []
    for joint, name in enumerate(skeleton.names):
        gltf.nodes.append(gl.Node(name=name, translation=(skeleton.offsets[joint] * scale).tolist()))
        joints.append(len(gltf.nodes) - 1)
        parent = skeleton.parents[joint]
        if parent >= 0:
            gltf.nodes[joints[parent]].children.append(joints[joint])
    for joint, site in sorted(skeleton.end_sites.items()):
        gltf.nodes.append(gl.Node(name=f"{skeleton.names[joint]}_end", translation=(site * scale).tolist(),
                                  extras={END_SITE_EXTRA: True}))
        gltf.nodes[joints[joint]].children.append(len(gltf.nodes) - 1)
    return joints


def _add_mannequin(gltf: gl.GLTF2, buffer: _Buffer, motion: Motion, scale: float, joints: list[int]) -> int:
    """The mannequin mesh, its material and its skin; return the index of the node that shows it."""
    skeleton = motion.skeleton
    body = mannequin(skeleton, scale)
    vertex_joints = np.zeros((len(body.positions), 4), dtype=np.uint16)
    vertex_joints[:, 0] = body.joints
    weights = np.zeros((len(body.positions), 4), dtype=np.float32)
    weights[:, 0] = 1.0  # rigid: every vertex follows one joint
    index_type = np.uint16 if len(body.positions) < 65535 else np.uint32
    attributes = gl.Attributes(
        POSITION=buffer.accessor(body.positions, gl.VEC3, gl.ARRAY_BUFFER, bounds=True),
        NORMAL=buffer.accessor(body.normals, gl.VEC3, gl.ARRAY_BUFFER),
        COLOR_0=buffer.accessor(body.colours, gl.VEC3, gl.ARRAY_BUFFER),
        JOINTS_0=buffer.accessor(vertex_joints, gl.VEC4, gl.ARRAY_BUFFER),
        WEIGHTS_0=buffer.accessor(weights, gl.VEC4, gl.ARRAY_BUFFER),
    )
    indices = buffer.accessor(body.indices.astype(index_type), gl.SCALAR, gl.ELEMENT_ARRAY_BUFFER)
    gltf.materials.append(gl.Material(name="mannequin", pbrMetallicRoughness=gl.PbrMetallicRoughness(
        baseColorFactor=[1.0, 1.0, 1.0, 1.0], metallicFactor=0.0, roughnessFactor=0.7)))
    gltf.meshes.append(gl.Mesh(name="mannequin", primitives=[
        gl.Primitive(attributes=attributes, indices=indices, material=0)]))
    # The inverse bind matrix of a joint undoes its rest pose: a translation by minus its rest position.
    inverse_bind = np.tile(np.eye(4, dtype=np.float32), (skeleton.num_joints, 1, 1))
    inverse_bind[:, :3, 3] = -rest_positions(skeleton) * scale
    column_major = np.transpose(inverse_bind, (0, 2, 1)).reshape(-1, 16)
    gltf.skins.append(gl.Skin(name="skeleton", joints=joints, skeleton=joints[0],
                              inverseBindMatrices=buffer.accessor(column_major, gl.MAT4)))
    gltf.nodes.append(gl.Node(name="mannequin", mesh=0, skin=0))
    return len(gltf.nodes) - 1


def _add_animation(gltf: gl.GLTF2, buffer: _Buffer, motion: Motion, scale: float, joints: list[int]) -> None:
    """One animation: a key per frame; rotations for every joint, translations where they move."""
    skeleton = motion.skeleton
    times = buffer.accessor((np.arange(motion.num_frames) / motion.fps).astype(np.float32), gl.SCALAR,
                            bounds=True)
    rotations = _continuous(motion.rotations)[..., [1, 2, 3, 0]]  # (T, J, 4) as glTF's (x, y, z, w)
    translations = motion.local_translations() * scale  # (T, J, 3)
    samplers: list[gl.AnimationSampler] = []
    channels: list[gl.AnimationChannel] = []

    def channel(joint: int, path: str, values: np.ndarray) -> None:
        output = buffer.accessor(values.astype(np.float32), gl.VEC4 if path == "rotation" else gl.VEC3)
        samplers.append(gl.AnimationSampler(input=times, output=output, interpolation=gl.ANIM_LINEAR))
        channels.append(gl.AnimationChannel(sampler=len(samplers) - 1,
                                            target=gl.AnimationChannelTarget(node=joints[joint], path=path)))

    for joint in range(skeleton.num_joints):
        channel(joint, "rotation", rotations[:, joint])
        if joint == 0 or (motion.joint_translations is not None and skeleton.has_position(joint)):
            channel(joint, "translation", translations[:, joint])
    gltf.animations = [gl.Animation(name="take", samplers=samplers, channels=channels,
                                    extras={"fps": motion.fps})]


def _continuous(quaternions: np.ndarray) -> np.ndarray:
    """Flip signs so each key lies in the hemisphere of the one before: linear interpolation between
    keys then takes the short way, as the motion did, in every player."""
    out = np.array(quaternions)  # (T, J, 4)
    if len(out) < 2:
        return out
    flips = np.where(np.sum(out[1:] * out[:-1], axis=-1) < 0, -1.0, 1.0)  # (T-1, J)
    out[1:] *= np.cumprod(flips, axis=0)[..., None]
    return out
