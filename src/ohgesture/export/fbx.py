"""FBX through Blender: the GLB we write, imported and exported again by Blender's Python module (bpy).

Autodesk's FBX SDK is closed and no maintained Python library writes skinned, animated FBX; Blender's
exporter is what Unity and Unreal users rely on. ``bpy`` (``pip install 'ohgesture[blender]'``) runs in
a subprocess: Blender keeps global state (its scene, add-ons and signal handlers) that must not leak
into the caller, and one slow start-up per file is cheap beside the export itself.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from ohgesture.atomic import atomic_path
from ohgesture.errors import InputFileError, OhgestureError
from ohgesture.export.gltf_writer import write_gltf
from ohgesture.motion.motion import Motion

BLENDER_TIMEOUT_S = 600


def blender_available() -> bool:
    """Whether Blender's Python module (the ``bpy`` wheel) is installed in this environment."""
    return importlib.util.find_spec("bpy") is not None


def write_fbx(motion: Motion, path: str | os.PathLike, mesh: bool = True, units: str | None = None) -> Path:
    """Write ``motion`` as FBX (an armature with its animation, and the mannequin) at ``path``, atomically."""
    path = Path(path)
    if not blender_available():
        raise OhgestureError("FBX export needs Blender's Python module: pip install 'ohgesture[blender]' "
                             "(or export .glb, which every engine reads)")
    with tempfile.TemporaryDirectory(prefix="ohgesture-fbx-") as scratch:
        glb = write_gltf(motion, Path(scratch) / "take.glb", mesh=mesh, units=units)
        try:
            with atomic_path(path) as temporary:
                _run_blender(glb, temporary, motion.fps, path)
        except OSError as error:
            raise InputFileError(path, f"cannot write the file ({error.strerror or error})") from None
    return path


def _run_blender(glb: Path, fbx: Path, fps: float, target: Path) -> None:
    command = [sys.executable, "-m", "ohgesture.export.blender_job", str(glb), str(fbx), repr(fps)]
    environment = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [
        str(Path(__file__).resolve().parents[2]), os.environ.get("PYTHONPATH")]))}
    done = subprocess.run(command, capture_output=True, text=True, timeout=BLENDER_TIMEOUT_S, env=environment)
    if done.returncode != 0 or not fbx.stat().st_size:
        lines = (done.stderr or done.stdout).strip().splitlines() or ["no message"]
        raise InputFileError(target, f"Blender could not write the FBX ({lines[-1]})")
