"""``ohgesture generate`` picks its writer by the output's suffix, and ``--rig`` retargets the result."""

from __future__ import annotations

import numpy as np
import pytest
import soundfile
from export_tools import REPO, assert_valid

from ohgesture.cli import main
from ohgesture.config import load_config
from ohgesture.data.preprocess import PreprocessSettings, preprocess
from ohgesture.data.synthetic import SAMPLE_RATE, synthesize_take, write_corpus
from ohgesture.export import read_gltf
from ohgesture.motion import read_bvh
from ohgesture.train import Trainer
from ohgesture.training_config import TrainConfig

CONFIGS = REPO / "configs"


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    root = tmp_path_factory.mktemp("corpus")
    write_corpus(root, takes=4, seconds=4, seed=3)
    cache = tmp_path_factory.mktemp("cache")
    preprocess("folder", root, cache, PreprocessSettings(fps=15.0, speech_encoder=None, text=False))
    settings = ["train.steps=4", "train.batch_size=4"]
    config = load_config(TrainConfig, CONFIGS / "ohgesture_tiny.yaml", settings)
    out = tmp_path_factory.mktemp("run")
    Trainer(config, cache, out).fit()
    return out / "checkpoint"


@pytest.fixture(scope="module")
def talk(tmp_path_factory):
    path = tmp_path_factory.mktemp("speech") / "talk.wav"
    soundfile.write(path, synthesize_take(50, seconds=2.0, seed=11).audio, SAMPLE_RATE)
    return path


def test_generate_writes_glb_and_bvh_by_suffix_and_retargets_onto_a_rig(checkpoint, talk, tmp_path):
    common = ["generate", "--checkpoint", str(checkpoint), "--audio", str(talk), "--steps", "2"]
    assert main([*common, "--out", str(tmp_path / "take.bvh")]) == 0
    assert main([*common, "--out", str(tmp_path / "take.glb")]) == 0
    assert main([*common, "--out", str(tmp_path / "mixamo.glb"), "--rig", "mixamo"]) == 0
    assert_valid(tmp_path / "take.glb", tmp_path / "mixamo.glb")

    bvh = read_bvh(tmp_path / "take.bvh")
    glb = read_gltf(tmp_path / "take.glb")
    np.testing.assert_allclose(glb.global_positions(), 0.01 * bvh.global_positions(), atol=1e-5)
    on_rig = read_gltf(tmp_path / "mixamo.glb")
    assert on_rig.skeleton.names[0] == "mixamorig:Hips" and on_rig.num_frames == bvh.num_frames


def test_generate_refuses_an_unsupported_suffix_before_any_work(tmp_path, capsys):
    args = ["generate", "--checkpoint", str(tmp_path / "absent"), "--audio", str(tmp_path / "absent.wav"),
            "--out", str(tmp_path / "take.mp4")]
    assert main(args) == 2
    message = capsys.readouterr().err.strip()
    assert message == (f"ohgesture generate: error: {tmp_path / 'take.mp4'}: cannot write .mp4: use "
                       ".bvh (BVH), .glb (binary glTF 2.0), .fbx (FBX, through Blender)")
    assert not list(tmp_path.iterdir())


def test_generate_refuses_an_unknown_rig_before_any_work(tmp_path, capsys):
    args = ["generate", "--checkpoint", str(tmp_path / "absent"), "--audio", str(tmp_path / "absent.wav"),
            "--out", str(tmp_path / "take.glb"), "--rig", "metahuman"]
    assert main(args) == 2
    assert "unknown rig 'metahuman'" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())
