"""``ohgesture export``: GLB and FBX from real takes, FBX read back through Blender; bad input."""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from export_tools import REPO, assert_valid, unavailable

from ohgesture import read_bvh, write_bvh
from ohgesture.cli import main
from ohgesture.export import read_gltf
from ohgesture.export.fbx import blender_available
from ohgesture.motion import read_smplx_npz

WAVE = REPO / "examples" / "wave.bvh"
BLENDER_READER = REPO / "tests" / "blender_read_fbx.py"


def zeggs_take(data_dir: Path, tmp_path: Path) -> Path:
    path = tmp_path / "take.bvh"
    write_bvh(read_bvh(data_dir / "zeggs" / "067_Speech_2_x_1_0_30fps.bvh").slice(0, 45), path)
    return path


def test_export_writes_a_valid_glb_with_and_without_the_body(data_dir, tmp_path, capsys):
    take = zeggs_take(data_dir, tmp_path)
    body, bones = tmp_path / "take.glb", tmp_path / "bones.glb"
    assert main(["export", str(take), "--out", str(body)]) == 0
    assert main(["export", str(take), "--out", str(bones), "--no-mesh"]) == 0
    assert "45 frames" in capsys.readouterr().out
    assert_valid(body, bones)
    assert bones.stat().st_size < body.stat().st_size
    motion = read_bvh(take)
    metres = 0.01 * motion.global_positions()
    np.testing.assert_allclose(read_gltf(body).global_positions(), metres, atol=2e-5)


def test_export_fbx_reads_back_through_blender(data_dir, tmp_path):
    if not blender_available():
        unavailable("Blender's Python module is not installed (pip install -e '.[blender]')")
    take = zeggs_take(data_dir, tmp_path)
    fbx = tmp_path / "take.fbx"
    assert main(["export", str(take), "--out", str(fbx)]) == 0
    dump = tmp_path / "fbx.json"
    done = subprocess.run([sys.executable, str(BLENDER_READER), str(fbx), str(dump)], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    read = json.loads(dump.read_text())

    motion = read_bvh(take)
    ours = motion.global_positions() * 0.01  # metres, Y up
    assert read["fps"] == pytest.approx(30.0) and read["end"] - read["start"] + 1 == motion.num_frames
    assert any(mesh["skinned_to"] and mesh["vertices"] > 1000 for mesh in read["meshes"])
    for frame in (0, 22, 44):
        bones = read["frames"][str(read["start"] + frame)]
        assert set(motion.skeleton.names) <= set(bones)
        blender = np.array([bones[name] for name in motion.skeleton.names])  # Z up, the front facing -Y
        ours_in_blender = ours[frame] @ np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]])  # (x, -z, y)
        assert np.abs(blender - ours_in_blender).max() < 1e-4 * 1.74, frame  # ZEGGS stands 1.74 m


@pytest.mark.parametrize("problem", ["no frames", "not a motion", "unwritable", "suffix", "units"])
def test_export_bad_input_is_one_line_and_leaves_nothing(tmp_path, capsys, problem):
    motion, out, extra = str(WAVE), tmp_path / "out" / "take.glb", []
    if problem == "no frames":
        text = WAVE.read_text().split("MOTION")[0] + "MOTION\nFrames: 0\nFrame Time: 0.033333\n"
        (tmp_path / "empty.bvh").write_text(text)
        motion = str(tmp_path / "empty.bvh")
    elif problem == "not a motion":
        (tmp_path / "take.glb").write_bytes(b"glTF but not really")
        motion = str(tmp_path / "take.glb")
    elif problem == "unwritable":
        (tmp_path / "out").write_text("a file where the folder should be")
    elif problem == "suffix":
        out = tmp_path / "take.obj"
    else:
        extra = ["--units", "km"]
    before = sorted(p.name for p in tmp_path.rglob("*"))
    with pytest.raises(SystemExit) if problem == "units" else contextlib.nullcontext():
        assert main(["export", motion, "--out", str(out), *extra]) == 2
    message = capsys.readouterr().err.strip().splitlines()[-1]
    assert message.startswith("ohgesture export: error: "), message
    if problem == "suffix":
        assert ".glb (binary glTF 2.0), .fbx" in message
    assert sorted(p.name for p in tmp_path.rglob("*")) == before


def test_export_reads_beat2_smplx_parameters_and_gltf(data_dir, tmp_path):
    npz = data_dir / "beat" / "2_scott_0_1_1_beat2_smplx.npz"
    out, again = tmp_path / "beat2.glb", tmp_path / "again.glb"
    assert main(["export", str(npz), "--out", str(out)]) == 0
    assert main(["export", str(out), "--out", str(again), "--no-mesh"]) == 0  # a GLB in, a GLB out
    assert_valid(out, again)
    motion = read_smplx_npz(npz).in_file_order()  # metres already; depth-first, as files list joints
    np.testing.assert_allclose(read_gltf(again).global_positions(), motion.global_positions(), atol=2e-5)
