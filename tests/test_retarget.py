"""Retargeting: ZEGGS onto a Mixamo-named A-pose rig and back, rigs without fingers, unknown rigs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ohgesture import read_bvh, write_bvh
from ohgesture.cli import main
from ohgesture.errors import OhgestureError
from ohgesture.export import write_gltf
from ohgesture.export.retarget import _next_common, load_rig, match_joints, retarget
from ohgesture.motion.motion import Motion
from ohgesture.motion.skeleton import Skeleton
from ohgesture.motion.subsets import rest_positions

ARM_DROP_DEG = 45.0


def zeggs(data_dir: Path) -> Motion:
    return read_bvh(data_dir / "zeggs" / "067_Speech_2_x_1_0_30fps.bvh").slice(600, 720)


def descendants(skeleton: Skeleton, joint: int) -> list[int]:
    below = [joint]
    for j in range(joint + 1, skeleton.num_joints):
        if skeleton.parents[j] in below:
            below.append(j)
    return below[1:]


def a_pose_mixamo_rig(path: Path) -> Path:
    """A Mixamo-named rig whose arms hang 45 degrees below the horizontal at rest, written as BVH."""
    skeleton = load_rig("mixamo").skeleton
    offsets = skeleton.offsets.copy()
    for side, sign in (("Left", -1.0), ("Right", 1.0)):
        turn = Rotation.from_euler("z", sign * ARM_DROP_DEG, degrees=True).as_matrix()
        below = descendants(skeleton, skeleton.index(f"mixamorig:{side}Arm"))
        offsets[below] = offsets[below] @ turn.T
    rig = Skeleton(skeleton.names, skeleton.parents, offsets)
    rest = Motion(rig, np.tile([1.0, 0, 0, 0], (1, rig.num_joints, 1)), offsets[:1], 30.0)
    if path.suffix == ".glb":
        write_gltf(rest, path, mesh=True)
    else:
        write_bvh(rest, path)
    return path


def bone_directions(motion: Motion, other: Skeleton) -> dict[str, np.ndarray]:
    """World direction of each bone between joints both skeletons have, (T, 3) per canonical joint."""
    ours, theirs = match_joints(motion.skeleton), match_joints(other)
    positions = motion.global_positions()
    out = {}
    for canonical, joint in ours.items():
        child = _next_common(canonical, ours, theirs) if canonical in theirs else None
        if child is not None:
            bone = positions[:, ours[child]] - positions[:, joint]
            out[canonical] = bone / np.linalg.norm(bone, axis=-1, keepdims=True)
    return out


def max_angle_deg(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> float:
    shared = sorted(set(a) & set(b))
    assert len(shared) >= 39  # 52 matched joints less the tips, head and toes
    cosines = np.concatenate([np.sum(a[name] * b[name], axis=-1) for name in shared])
    return float(np.degrees(np.arccos(np.clip(cosines, -1, 1))).max())


@pytest.mark.parametrize("suffix", [".bvh", ".glb"])
def test_zeggs_to_an_a_pose_mixamo_rig_and_back_keeps_bone_directions(data_dir, tmp_path, suffix):
    motion = zeggs(data_dir)
    rig = load_rig(a_pose_mixamo_rig(tmp_path / f"mixamo_a_pose{suffix}"))
    rest_arm = rest_positions(rig.skeleton)[[rig.skeleton.index("mixamorig:LeftArm"),
                                             rig.skeleton.index("mixamorig:LeftForeArm")]]
    drop = np.degrees(np.arctan2(rest_arm[0, 1] - rest_arm[1, 1], rest_arm[1, 0] - rest_arm[0, 0]))
    assert drop == pytest.approx(ARM_DROP_DEG, abs=1e-6)  # the rig really rests in an A-pose

    on_rig = retarget(motion, rig, report=None)
    back = retarget(on_rig, load_rig(data_dir / "zeggs" / "067_Speech_2_x_1_0_30fps.bvh"), report=None)

    # On the A-pose rig the arms point where ZEGGS's (T-pose at rest) do: raised is raised.
    source = bone_directions(motion, rig.skeleton)
    assert max_angle_deg(bone_directions(on_rig, motion.skeleton), source) < 2.0
    assert max_angle_deg(bone_directions(back, rig.skeleton), source) < 2.0
    # The root moves by the source's hip displacement scaled by the ratio of the hip heights.
    hips = motion.global_positions()[:, 0]
    rig_hips = on_rig.global_positions()[:, rig.skeleton.index("mixamorig:Hips")]
    ratio = np.ptp(rig_hips[:, 0]) / np.ptp(hips[:, 0])
    rest_rig, rest_zeggs = rest_positions(rig.skeleton), rest_positions(motion.skeleton)
    heights = (rest_rig[0, 1] - rest_rig[:, 1].min()) / (rest_zeggs[0, 1] - rest_zeggs[:, 1].min())
    assert ratio == pytest.approx(heights, rel=1e-6)


def test_a_rig_without_fingers_drops_them_and_says_so(data_dir):
    lines: list[str] = []
    moved = retarget(zeggs(data_dir), load_rig("bandai"), report=lines.append)
    assert any("the rig has no fingers: dropping the motion's 30 finger joints" in line for line in lines)
    assert moved.skeleton.num_joints == 21 and "Hand_L" in moved.skeleton.names


def test_a_rig_with_no_recognisable_names_fails_naming_what_was_looked_for(tmp_path):
    skeleton = Skeleton(["bone_a", "bone_b", "bone_c"], np.array([-1, 0, 1]), np.eye(3) * 10)
    path = tmp_path / "odd.bvh"
    write_bvh(Motion(skeleton, np.tile([1.0, 0, 0, 0], (1, 3, 1)), np.zeros((1, 3)), 30.0), path)
    with pytest.raises(OhgestureError) as error:
        retarget(read_bvh(path), load_rig(path), report=None)
    message = str(error.value)
    assert "\n" not in message and "no joint names recognised" in message
    assert "mixamorig:Hips" in message and "hips" in message and "pelvis" in message


def test_retarget_command_writes_the_rig_and_reports(data_dir, tmp_path, capsys):
    source = tmp_path / "take.bvh"
    write_bvh(zeggs(data_dir), source)
    out = tmp_path / "take_mixamo.bvh"
    assert main(["retarget", str(source), "--to", "mixamo", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "52 joints matched" in printed
    written = read_bvh(out)
    assert written.skeleton.names[0] == "mixamorig:Hips" and written.num_frames == 120


@pytest.mark.parametrize("problem", ["unknown preset", "not a rig", "no frames", "unwritable", "suffix"])
def test_retarget_command_bad_input_is_one_line_and_leaves_nothing(tmp_path, capsys, problem):
    wave = Path(__file__).resolve().parents[1] / "examples" / "wave.bvh"
    motion, to, out = str(wave), "mixamo", tmp_path / "out" / "take.bvh"
    if problem == "unknown preset":
        to = "metahuman"
    elif problem == "not a rig":
        (tmp_path / "rig.glb").write_bytes(b"this is not a glTF file")
        to = str(tmp_path / "rig.glb")
    elif problem == "no frames":
        text = wave.read_text().split("MOTION")[0] + "MOTION\nFrames: 0\nFrame Time: 0.033333\n"
        (tmp_path / "empty.bvh").write_text(text)
        motion = str(tmp_path / "empty.bvh")
    elif problem == "unwritable":
        (tmp_path / "out").write_text("a file where the folder should be")
    else:
        out = tmp_path / "take.abc"
    before = sorted(p.name for p in tmp_path.rglob("*"))
    assert main(["retarget", motion, "--to", to, "--out", str(out)]) == 2
    message = capsys.readouterr().err.strip()
    assert message.startswith("ohgesture retarget: error: ") and "\n" not in message, message
    assert sorted(p.name for p in tmp_path.rglob("*")) == before
