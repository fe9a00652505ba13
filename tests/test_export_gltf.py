"""glTF export: real takes written as GLB, read back, checked by the Khronos validator and by three.js."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from export_tools import CHROMIUM, CHROMIUM_ARGS, REPO, assert_valid, unavailable, validate
from scipy.spatial.transform import Rotation

from ohgesture import read_bvh
from ohgesture.errors import OhgestureError
from ohgesture.export import read_gltf, write_gltf
from ohgesture.export.mannequin import mannequin
from ohgesture.export.units import metres_per_unit, rest_extent
from ohgesture.motion import read_smplx_npz
from ohgesture.motion.kinematics import forward_kinematics
from ohgesture.motion.motion import Motion
from ohgesture.motion.rotations import matrix_to_quat, quat_slerp, quat_to_matrix
from ohgesture.motion.skeleton import Skeleton
from ohgesture.motion.subsets import rest_positions

WAVE = REPO / "examples" / "wave.bvh"
THREE = REPO / "src" / "ohgesture" / "render" / "three"
PAGE = REPO / "tests" / "js" / "play_gltf.html"


def take(data_dir: Path, corpus: str) -> Motion:
    """A short real take: ZEGGS (cm), Bandai (cm, six channels on every joint), BEAT2 (SMPL-X, metres)."""
    if corpus == "zeggs":
        return read_bvh(data_dir / "zeggs" / "067_Speech_2_x_1_0_30fps.bvh").slice(300, 420)
    if corpus == "bandai":
        return read_bvh(data_dir / "bandai_namco_motion1" / "dataset-1_bye_angry_001.bvh")
    return read_smplx_npz(data_dir / "beat" / "2_scott_0_1_1_beat2_smplx.npz").slice(0, 90)


@pytest.mark.parametrize("corpus", ["zeggs", "bandai", "beat2"])
@pytest.mark.parametrize("mesh", [True, False])
def test_reading_back_gives_the_global_positions_in_metres(data_dir, tmp_path, corpus, mesh):
    motion = take(data_dir, corpus)
    path = write_gltf(motion, tmp_path / "take.glb", mesh=mesh)
    back = read_gltf(path)
    metres = metres_per_unit(motion.skeleton)

    assert metres == (1.0 if corpus == "beat2" else 0.01)
    assert back.num_frames == motion.num_frames and back.fps == motion.fps
    assert back.skeleton.names == motion.in_file_order().skeleton.names
    height = rest_extent(motion.skeleton) * metres
    error = np.abs(back.global_positions() - motion.in_file_order().global_positions() * metres).max()
    assert error < 1e-4 * height
    report = validate(path)[0]
    assert report["errors"] == 0, report["messages"]
    assert report["info"]["animationCount"] == 1 and report["info"]["hasSkins"] == mesh
    assert (report["info"]["totalTriangleCount"] > 1000) == mesh


def test_units_given_by_hand_scale_the_file(tmp_path):
    motion = read_bvh(WAVE)  # 50 units across: centimetres, unless the user says otherwise
    as_metres = read_gltf(write_gltf(motion, tmp_path / "m.glb", units="m"))
    as_cm = read_gltf(write_gltf(motion, tmp_path / "cm.glb", units="cm"))

    np.testing.assert_allclose(as_cm.global_positions(), 0.01 * as_metres.global_positions(), atol=1e-7)
    assert_valid(tmp_path / "m.glb", tmp_path / "cm.glb")


def test_a_size_that_tells_no_unit_is_refused(tmp_path):
    motion = read_bvh(WAVE)
    skeleton = motion.skeleton
    tiny = Motion(Skeleton(skeleton.names, skeleton.parents, skeleton.offsets * 0.1), motion.rotations,
                  motion.root_positions * 0.1, motion.fps)  # 5 units across: neither metres nor cm
    with pytest.raises(OhgestureError, match="--units cm or --units m"):
        write_gltf(tiny, tmp_path / "x.glb")
    assert not list(tmp_path.iterdir())


def test_a_motion_without_frames_is_refused(tmp_path):
    motion = read_bvh(WAVE).slice(0, 0)
    with pytest.raises(OhgestureError, match="no frames"):
        write_gltf(motion, tmp_path / "x.glb")
    assert not list(tmp_path.iterdir())


# --- three.js in headless Chromium ------------------------------------------------------------------


def reference_pose(motion: Motion, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """Global rotations (J, 3, 3) and positions (J, 3) at a time between frames, as a glTF player
    interpolates: local rotations slerped, translations linear, then forward kinematics."""
    frame = seconds * motion.fps
    k = int(np.floor(frame))
    weight = frame - k
    rotations = quat_slerp(motion.rotations[k], motion.rotations[k + 1], weight)
    roots = (1 - weight) * motion.root_positions[k] + weight * motion.root_positions[k + 1]
    translations = None
    if motion.joint_translations is not None:
        pair = motion.joint_translations[k : k + 2]
        translations = ((1 - weight) * pair[0] + weight * pair[1])[None]
    between = Motion(motion.skeleton, rotations[None], roots[None], motion.fps, translations)
    world, positions = forward_kinematics(motion.skeleton.parents, between.rotations,
                                          between.local_translations())
    return world[0], positions[0]


@pytest.fixture(scope="module")
def browser():
    if not CHROMIUM.exists():
        unavailable(f"{CHROMIUM} not installed (apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        unavailable("the playwright package is not installed")
    with sync_playwright() as playwright:
        launched = playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        yield launched
        launched.close()


def play_in_three(browser, glb: Path, joints: list[str], times: list[float], vertices: list[int]) -> dict:
    """Open the three.js test page on a made-up origin whose files are served from disk (no socket)."""
    files = {"/play.html": PAGE, "/take.glb": glb}
    page = browser.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))

    def serve(route):
        path = route.request.url.split("http://ohgesture.test", 1)[1].split("?", 1)[0]
        file = files.get(path)
        if path.startswith("/three/"):
            file = THREE / path.removeprefix("/three/")
        if file is None or not file.is_file():
            route.fulfill(status=404, body="not found")
            return
        kind = {".html": "text/html", ".js": "text/javascript", ".glb": "model/gltf-binary"}[file.suffix]
        route.fulfill(status=200, body=file.read_bytes(), content_type=kind)

    page.route("http://ohgesture.test/**", serve)
    try:
        query = "&".join(f"{key}={','.join(map(str, values))}"
                         for key, values in (("joints", joints), ("times", times), ("vertices", vertices)))
        page.goto(f"http://ohgesture.test/play.html?{query}")
        page.wait_for_function("() => window.result !== undefined", timeout=30_000)
        result = page.evaluate("() => window.result")
    finally:
        page.close()
    assert errors == [] and "error" not in result, (errors, result)
    return result


@pytest.mark.parametrize("corpus,hand", [("zeggs", "RightHand"), ("bandai", "Hand_R")])
def test_three_js_plays_the_hand_where_we_put_it(browser, data_dir, tmp_path, corpus, hand):
    motion = take(data_dir, corpus).in_file_order()
    glb = write_gltf(motion, tmp_path / "take.glb")
    times = [0.0, 1.2345, (motion.num_frames - 1) / motion.fps]
    metres = metres_per_unit(motion.skeleton)
    body = mannequin(motion.skeleton, metres)
    joint = motion.skeleton.index(hand)
    carrier = joint if np.any(body.joints == joint) else int(motion.skeleton.parents[joint])  # Bandai: a
    vertex = int(np.flatnonzero(body.joints == carrier)[0])  # hand without a bone; then the forearm's
    result = play_in_three(browser, glb, [hand, "Head"], times, [vertex])

    height = rest_extent(motion.skeleton) * metres
    bind = rest_positions(motion.skeleton)[carrier] * metres
    assert result["skinned"] == 1
    assert result["duration"] == pytest.approx((motion.num_frames - 1) / motion.fps, abs=1e-5)
    for seconds, played, skinned in zip(times, result["positions"][hand], result["skinnedVertices"][0],
                                        strict=True):
        world, positions = reference_pose(motion, min(seconds, (motion.num_frames - 1.001) / motion.fps))
        assert np.abs(np.array(played) - positions[joint] * metres).max() < 1e-4 * height, seconds
        # Rigid skinning: the vertex keeps its place in the hand's frame, as it was in the bind pose.
        expected = positions[carrier] * metres + world[carrier] @ (body.positions[vertex] - bind)
        assert np.abs(np.array(skinned) - expected).max() < 1e-4 * height, seconds


def test_an_engine_rig_with_rest_rotations_under_a_scaled_armature_reads_the_same(data_dir, tmp_path):
    """Engine rigs turn every joint's frame at rest and hang the skeleton under an ``Armature`` node with
    a scale. Build one from a real take: joint j's frame turned by Q_j, so local rotations become
    ``Q_parent^T r_j Q_j``, offsets ``Q_parent^T t_j`` and the rest rotation ``Q_parent^T Q_j``."""
    import pygltflib as gl

    motion = take(data_dir, "zeggs").in_file_order()
    skeleton = motion.skeleton
    turns = Rotation.random(skeleton.num_joints, random_state=4).as_matrix()  # Q_j, (J, 3, 3)
    parents = skeleton.parents
    turn_parent = np.where((parents >= 0)[:, None, None], turns[np.maximum(parents, 0)], np.eye(3))
    local = quat_to_matrix(motion.rotations)
    turned_local = np.swapaxes(turn_parent, -1, -2) @ local @ turns  # (T, J, 3, 3)
    offsets = np.einsum("jba,jb->ja", turn_parent, skeleton.offsets)
    offsets[0] = skeleton.offsets[0]
    rig = Motion(Skeleton(skeleton.names, parents, offsets, skeleton.channels), matrix_to_quat(turned_local),
                 motion.root_positions, motion.fps)
    path = write_gltf(rig, tmp_path / "rig.glb", mesh=False, units="m")  # centimetre numbers ...
    gltf = gl.GLTF2().load(str(path))
    rest = Rotation.from_matrix(np.swapaxes(turn_parent, -1, -2) @ turns).as_quat()  # (x, y, z, w)
    for joint in range(skeleton.num_joints):
        gltf.nodes[joint].rotation = rest[joint].tolist()
    gltf.nodes.append(gl.Node(name="Armature", children=[0], scale=[0.01, 0.01, 0.01]))  # ... scaled to m
    gltf.scenes[0].nodes = [len(gltf.nodes) - 1]
    gltf.save_binary(str(path))
    assert_valid(path)

    back = read_gltf(path)
    assert back.skeleton.names == skeleton.names
    np.testing.assert_allclose(back.global_positions(), 0.01 * motion.global_positions(), atol=1e-6)
    np.testing.assert_allclose(rest_positions(back.skeleton), 0.01 * rest_positions(skeleton), atol=1e-6)
