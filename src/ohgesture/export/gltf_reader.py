"""Read a glTF 2.0 skeleton and its animation (GLB or .gltf, pygltflib) into a :class:`Motion` in metres.

Any rig reads, not only ours: the joints are the skin's (or, with no skin, the animated nodes),
nodes above the root (an ``Armature`` node with a scale or a turn) are folded into the root, and rest
rotations (engine rigs rarely have the identity there) are baked out, so the Motion has BVH's identity
rest pose with the same world positions: each joint's offset is its rest position relative to its parent
in world axes. Keys are sampled at the animation's frame rate (``extras.fps`` where we wrote it, else the
keys' spacing); rotations are slerped and translations interpolated linearly (cubic-spline tracks are
read through their key values).
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pygltflib as gl
from scipy.spatial.transform import Rotation, Slerp

from ohgesture.errors import InputFileError
from ohgesture.export.gltf_writer import END_SITE_EXTRA
from ohgesture.motion.motion import Motion
from ohgesture.motion.rotations import matrix_to_quat
from ohgesture.motion.skeleton import DEFAULT_JOINT_CHANNELS, DEFAULT_ROOT_CHANNELS, Skeleton

_COMPONENTS = {gl.FLOAT: np.float32, gl.UNSIGNED_BYTE: np.uint8, gl.UNSIGNED_SHORT: np.uint16,
               gl.UNSIGNED_INT: np.uint32, gl.BYTE: np.int8, gl.SHORT: np.int16}
_WIDTH = {gl.SCALAR: 1, gl.VEC2: 2, gl.VEC3: 3, gl.VEC4: 4, gl.MAT4: 16}
_NORMALISED = {np.int8: 127.0, np.uint8: 255.0, np.int16: 32767.0, np.uint16: 65535.0}


@dataclass
class _Tracks:
    """Sampled local TRS of every node over the frames: translations (T, N, 3), rotations (T, N, 4) xyzw,
    scales (N, 3, 3) (rest only), and which nodes had a translation channel."""

    translations: np.ndarray
    rotations: np.ndarray
    scales: np.ndarray
    animated_translation: set[int]


def read_gltf(path: str | os.PathLike) -> Motion:
    """The skeleton and first animation of a glTF/GLB file as a Motion (metres, identity rest pose).

    A file with no animation gives one frame in the rest pose: that is how a rig is read.
    """
    path = Path(path)
    gltf = _load(path)
    nodes = gltf.nodes
    joints, parents = _joints(gltf, path)
    fps, times = _frame_times(gltf)
    tracks = _sample(gltf, times, path)
    rest = _sample(gltf, np.zeros(1), path, animation=False)
    world_rot, world_pos = _world(nodes, joints, tracks)  # (T, J, 3, 3), (T, J, 3)
    rest_rot, rest_pos = _world(nodes, joints, rest)
    # Bake the rest rotations out: G'_j = G_j R0_j^T turns every joint's rest frame into the world's.
    baked = world_rot @ np.swapaxes(rest_rot[0], -1, -2)  # (T, J, 3, 3)
    offsets = rest_pos[0] - np.where(parents[:, None] >= 0, rest_pos[0][np.maximum(parents, 0)], 0.0)
    parent_rot = np.where((parents >= 0)[None, :, None, None], baked[:, np.maximum(parents, 0)], np.eye(3))
    local = np.swapaxes(parent_rot, -1, -2) @ baked
    moving = [j for j, node in enumerate(joints) if j > 0 and node in tracks.animated_translation]
    channels = [DEFAULT_ROOT_CHANNELS if j == 0 or j in moving else DEFAULT_JOINT_CHANNELS
                for j in range(len(joints))]
    names = _unique([nodes[node].name or f"joint{node}" for node in joints])
    end_sites = _end_sites(gltf, joints, rest_rot[0])
    skeleton = Skeleton(names, parents, offsets, channels, end_sites)
    translations = None
    if moving:
        relative = world_pos - np.where(parents[:, None] >= 0, world_pos[:, np.maximum(parents, 0)], 0.0)
        translations = np.einsum("tjba,tjb->tja", parent_rot, relative)  # R_parent^T (p_j - p_parent)
    return Motion(skeleton, matrix_to_quat(local), world_pos[:, 0], fps, translations)


def _load(path: Path) -> gl.GLTF2:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # pygltflib warns, then fails, on a file that is not glTF
            gltf = gl.GLTF2().load(str(path))
    except FileNotFoundError:
        raise InputFileError(path, "file not found") from None
    except Exception as error:  # pygltflib raises whatever its JSON and struct parsing raise
        raise InputFileError(path, f"not a readable glTF file ({type(error).__name__}: {error})") from None
    if gltf is None or not gltf.nodes:
        raise InputFileError(path, "not a rig: the glTF file has no nodes")
    gltf.convert_buffers(gl.BufferFormat.BINARYBLOB)
    return gltf


def _joints(gltf: gl.GLTF2, path: Path) -> tuple[list[int], np.ndarray]:
    """Joint node indices, parents first (depth-first), and each one's parent position in that list.

    The joints are the skin's; without a skin, the animated nodes and the mesh-less nodes below them;
    without an animation either (a bare rig), every node without a mesh or camera.
    """
    parent_of = {child: index for index, node in enumerate(gltf.nodes) for child in node.children}
    bare = {i for i, node in enumerate(gltf.nodes) if node.mesh is None and node.camera is None}
    if gltf.skins:
        candidates = set(gltf.skins[0].joints)
    elif gltf.animations:  # the animated nodes and what hangs below them, not an Armature node above
        animated = {c.target.node for c in gltf.animations[0].channels if c.target.node is not None}
        candidates = {n for root in animated for n in _subtree(gltf.nodes, root, bare)} & bare
    else:
        candidates = bare
    candidates -= {i for i, node in enumerate(gltf.nodes) if (node.extras or {}).get(END_SITE_EXTRA)}
    roots = [j for j in candidates if parent_of.get(j) not in candidates]
    if not roots:
        raise InputFileError(path, "not a rig: the glTF file has no joints")
    if len(roots) > 1:
        # Several trees: an engine rig often has a lone helper node beside its skeleton; keep the largest.
        roots.sort(key=lambda root: -len(_subtree(gltf.nodes, root, candidates)))
    order = _subtree(gltf.nodes, roots[0], candidates)
    position = {node: i for i, node in enumerate(order)}
    parents = np.array([position.get(parent_of.get(node), -1) if i else -1 for i, node in enumerate(order)])
    return order, parents


def _subtree(nodes: list[gl.Node], root: int, keep: set[int]) -> list[int]:
    order, stack = [], [root]
    while stack:
        node = stack.pop()
        order.append(node)
        stack.extend(reversed([c for c in nodes[node].children if c in keep]))
    return order


def _frame_times(gltf: gl.GLTF2) -> tuple[float, np.ndarray]:
    """Frame rate and the times of the frames to sample, (T,)."""
    if not gltf.animations:
        return 30.0, np.zeros(1)
    animation = gltf.animations[0]
    keys = np.unique(np.concatenate([_accessor(gltf, s.input).ravel() for s in animation.samplers]))
    fps = (animation.extras or {}).get("fps")
    if not fps:
        steps = np.diff(keys)
        fps = float(round(1.0 / np.median(steps), 3)) if len(steps) else 30.0
    frames = round((keys.max() - keys.min()) * fps) + 1
    return float(fps), keys.min() + np.arange(frames) / fps


def _accessor(gltf: gl.GLTF2, index: int) -> np.ndarray:
    """An accessor's values as float64, (count, width); normalised integers scaled to [0, 1] or [-1, 1]."""
    accessor = gltf.accessors[index]
    dtype = np.dtype(_COMPONENTS[accessor.componentType])
    width = _WIDTH[accessor.type]
    if accessor.bufferView is None:
        return np.zeros((accessor.count, width))
    view = gltf.bufferViews[accessor.bufferView]
    blob = gltf.binary_blob()
    start = (view.byteOffset or 0) + (accessor.byteOffset or 0)
    stride = view.byteStride or dtype.itemsize * width
    rows = np.ndarray((accessor.count, width), dtype=dtype, buffer=blob, offset=start,
                      strides=(stride, dtype.itemsize))
    values = rows.astype(np.float64)
    if accessor.normalized and dtype.type in _NORMALISED:
        values = np.maximum(values / _NORMALISED[dtype.type], -1.0)
    return values


def _sample(gltf: gl.GLTF2, times: np.ndarray, path: Path, animation: bool = True) -> _Tracks:
    """Every node's local translation, rotation and (rest) scale at ``times``."""
    count, frames = len(gltf.nodes), len(times)
    translations = np.zeros((frames, count, 3))
    rotations = np.tile([0.0, 0.0, 0.0, 1.0], (frames, count, 1))
    scales = np.tile(np.eye(3), (count, 1, 1))
    for index, node in enumerate(gltf.nodes):
        if node.matrix is not None and node.matrix != [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]:
            matrix = np.array(node.matrix, dtype=np.float64).reshape(4, 4).T
            size = np.linalg.norm(matrix[:3, :3], axis=0)
            translations[:, index] = matrix[:3, 3]
            rotations[:, index] = Rotation.from_matrix(matrix[:3, :3] / size).as_quat()
            scales[index] = np.diag(size)
            continue
        if node.translation is not None:
            translations[:, index] = node.translation
        if node.rotation is not None:
            rotations[:, index] = np.asarray(node.rotation) / np.linalg.norm(node.rotation)
        if node.scale is not None:
            scales[index] = np.diag(node.scale)
    moved: set[int] = set()
    if animation and gltf.animations:
        for channel in gltf.animations[0].channels:
            target = channel.target
            if target.node is None or target.path not in ("translation", "rotation"):
                continue  # scale and morph weights do not move a skeleton's joints
            sampler = gltf.animations[0].samplers[channel.sampler]
            keys = _accessor(gltf, sampler.input).ravel()
            values = _accessor(gltf, sampler.output)
            if sampler.interpolation == gl.ANIM_CUBICSPLINE:
                values = values[1::3]  # (in-tangent, value, out-tangent) per key
            if len(values) != len(keys):
                raise InputFileError(path, f"animation channel of node {target.node} has {len(keys)} times "
                                           f"but {len(values)} values")
            step = sampler.interpolation == gl.ANIM_STEP
            if target.path == "translation":
                translations[:, target.node] = _interpolate(keys, values, times, step)
                moved.add(target.node)
            else:
                rotations[:, target.node] = _slerp(keys, values, times, step)
    return _Tracks(translations, rotations, scales, moved)


def _interpolate(keys: np.ndarray, values: np.ndarray, times: np.ndarray, step: bool) -> np.ndarray:
    if step:
        return values[np.clip(np.searchsorted(keys, times, side="right") - 1, 0, len(keys) - 1)]
    return np.stack([np.interp(times, keys, values[:, axis]) for axis in range(values.shape[1])], axis=-1)


def _slerp(keys: np.ndarray, values: np.ndarray, times: np.ndarray, step: bool) -> np.ndarray:
    """(T, 4) xyzw at ``times``; constant outside the keys, as glTF players hold the end keys."""
    values = values / np.linalg.norm(values, axis=-1, keepdims=True)
    if step or len(keys) == 1:
        return values[np.clip(np.searchsorted(keys, times, side="right") - 1, 0, len(keys) - 1)]
    return Slerp(keys, Rotation.from_quat(values))(np.clip(times, keys[0], keys[-1])).as_quat()


def _world(nodes: list[gl.Node], joints: list[int], tracks: _Tracks) -> tuple[np.ndarray, np.ndarray]:
    """World rotation (T, J, 3, 3) and position (T, J, 3) of each joint, nodes above the root included.

    Scales (of an ``Armature`` node, say) are kept in the positions; rotations are made orthonormal.
    """
    parent_of = {child: index for index, node in enumerate(nodes) for child in node.children}
    frames = len(tracks.translations)
    cache: dict[int, np.ndarray] = {}

    def matrix(node: int) -> np.ndarray:  # (T, 4, 4)
        if node not in cache:
            local = np.tile(np.eye(4), (frames, 1, 1))
            local[:, :3, :3] = Rotation.from_quat(tracks.rotations[:, node]).as_matrix() @ tracks.scales[node]
            local[:, :3, 3] = tracks.translations[:, node]
            parent = parent_of.get(node)
            cache[node] = local if parent is None else matrix(parent) @ local
        return cache[node]

    stacked = np.stack([matrix(node) for node in joints], axis=1)  # (T, J, 4, 4)
    linear = stacked[..., :3, :3]
    return linear / np.linalg.norm(linear, axis=-2, keepdims=True), stacked[..., :3, 3]


def _end_sites(gltf: gl.GLTF2, joints: list[int], rest_rot: np.ndarray) -> dict[int, np.ndarray]:
    """Our End Site marker nodes as offsets in world axes (the frame of the baked rest pose)."""
    sites = {}
    for j, node in enumerate(joints):
        for child in gltf.nodes[node].children:
            if (gltf.nodes[child].extras or {}).get(END_SITE_EXTRA):
                sites[j] = rest_rot[j] @ np.asarray(gltf.nodes[child].translation or [0.0, 0.0, 0.0])
    return sites


def _unique(names: list[str]) -> list[str]:
    seen: dict[str, int] = {}
    out = []
    for name in names:
        seen[name] = seen.get(name, 0) + 1
        out.append(name if seen[name] == 1 else f"{name}.{seen[name] - 1}")
    return out
