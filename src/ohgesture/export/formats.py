"""Motion files by suffix: which reader opens an input and which writer an output needs.

The commands (``generate``, ``export``, ``retarget``) check an output's suffix before any work, so an
unsupported one is refused at once with the list of formats.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from ohgesture.errors import InputFileError
from ohgesture.motion.motion import Motion

OUTPUT_FORMATS = {".bvh": "BVH", ".glb": "binary glTF 2.0", ".fbx": "FBX, through Blender"}
INPUT_FORMATS = {".bvh": "BVH", ".glb": "binary glTF 2.0", ".gltf": "glTF 2.0", ".npz": "SMPL-X parameters"}


def check_output(path: str | os.PathLike, formats: dict[str, str] = OUTPUT_FORMATS) -> Path:
    """``path`` if its suffix names a format we write; otherwise an error listing them."""
    path = Path(path)
    if path.suffix.lower() not in formats:
        listed = ", ".join(f"{suffix} ({name})" for suffix, name in formats.items())
        raise InputFileError(path, f"cannot write {path.suffix or 'a file without a suffix'}: use {listed}")
    return path


def npz_bytes(motion: Motion) -> bytes:
    """The arrays ``generate --npz`` and the server's ``format=npz`` give: rotations, root, joint
    positions, fps and joint names."""
    buffer = io.BytesIO()
    np.savez(buffer, rotations=motion.rotations.astype(np.float32), root=motion.root_positions,
             positions=motion.global_positions().astype(np.float32), fps=motion.fps,
             joints=np.array(motion.skeleton.names))
    return buffer.getvalue()


def read_motion(path: str | os.PathLike) -> Motion:
    """A motion from a BVH, glTF/GLB or SMPL-X ``.npz`` file, by its suffix."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in INPUT_FORMATS:
        listed = ", ".join(INPUT_FORMATS)
        raise InputFileError(path, f"cannot read {suffix or 'a file without a suffix'}: use {listed}")
    if not path.is_file():
        raise InputFileError(path, "file not found")
    if suffix == ".bvh":
        from ohgesture.motion.bvh import read_bvh

        return read_bvh(path)
    if suffix == ".npz":
        from ohgesture.motion.smplx import read_smplx_npz

        return read_smplx_npz(path)
    from ohgesture.export.gltf_reader import read_gltf

    return read_gltf(path)


def write_motion(motion: Motion, path: str | os.PathLike, units: str | None = None,
                 mesh: bool = True) -> Path:
    """Write ``motion`` in the format ``path``'s suffix names (BVH keeps the file's own units)."""
    path = check_output(path)
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        from ohgesture.motion.bvh import write_bvh

        write_bvh(motion, path)
    elif suffix == ".glb":
        from ohgesture.export.gltf_writer import write_gltf

        write_gltf(motion, path, mesh=mesh, units=units)
    else:
        from ohgesture.export.fbx import write_fbx

        write_fbx(motion, path, mesh=mesh, units=units)
    return path
