"""Preprocessing into a feature cache and training windows over it."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from safetensors.numpy import load_file

from ohgesture.cli import main
from ohgesture.data.normalize import denormalize, normalize
from ohgesture.data.preprocess import PreprocessSettings, preprocess, semantic_scores
from ohgesture.data.synthetic import write_corpus
from ohgesture.data.windows import Cache, WindowDataset, WindowSettings
from ohgesture.errors import InputFileError
from ohgesture.motion import read_bvh

FAST = PreprocessSettings(fps=15.0, speech_encoder=None, text=False)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    root = tmp_path_factory.mktemp("corpus")
    write_corpus(root, takes=8, seconds=5, seed=0)
    return root


@pytest.fixture(scope="module")
def cache(corpus, tmp_path_factory):
    out = tmp_path_factory.mktemp("cache")
    preprocess("folder", corpus, out, FAST)
    return out


def test_index_lists_takes_splits_and_feature_shapes(cache):
    index = json.loads((cache / "index.json").read_text())
    assert len(index["takes"]) == 8 and index["skipped"] == []
    assert {t["split"] for t in index["takes"]} == {"train", "test"}
    assert index["fps"] == 15 and index["features"]["motion"] == [52, 6]
    assert index["features"]["acoustic"] == [110]
    assert index["labels"]["names"][:4] == ["neutral", "happiness", "anger", "sadness"]
    for take in index["takes"]:
        arrays = load_file(cache / take["file"])
        assert arrays["motion"].shape[0] == take["frames"] == 75 == arrays["acoustic"].shape[0]
    assert read_bvh(cache / "skeleton.bvh").skeleton.num_joints == 52


def test_statistics_come_from_the_train_split_only(cache):
    index = json.loads((cache / "index.json").read_text())
    train = [load_file(cache / t["file"])["motion"] for t in index["takes"] if t["split"] == "train"]
    every = [load_file(cache / t["file"])["motion"] for t in index["takes"]]
    statistics = load_file(cache / "normalizer.safetensors")
    np.testing.assert_allclose(statistics["motion_mean"], np.concatenate(train).mean(axis=0), atol=1e-5)
    assert not np.allclose(statistics["motion_mean"], np.concatenate(every).mean(axis=0), atol=1e-5)


def test_channels_that_never_move_are_pinned_to_their_constant(cache):
    index = json.loads((cache / "index.json").read_text())
    train = np.concatenate([load_file(cache / t["file"])["motion"]
                            for t in index["takes"] if t["split"] == "train"])
    statistics = load_file(cache / "normalizer.safetensors")
    still = statistics["motion_still"]
    np.testing.assert_array_equal(still, np.ptp(train, axis=0) < 1e-4)
    assert 0 < still.sum() < still.size  # the synthetic fingers never move; the arms do
    np.testing.assert_array_equal(statistics["motion_std"][still], 1.0)  # unscaled, not blown up
    noisy = np.random.default_rng(0).normal(size=(5, *still.shape)).astype(np.float32)
    raw = denormalize(noisy, statistics, "motion")
    constants = np.broadcast_to(statistics["motion_mean"][still], (5, still.sum()))
    np.testing.assert_array_equal(raw[:, still], constants)
    moving = ~still
    np.testing.assert_allclose(normalize(raw, statistics, "motion")[:, moving], noisy[:, moving], atol=1e-4)


def test_rerun_skips_finished_takes_and_an_interrupted_run_resumes(corpus, tmp_path):
    out = tmp_path / "cache"

    def stop_after_three(done, total):
        if done == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        preprocess("folder", corpus, out, FAST, progress=stop_after_three)
    finished = sorted((out / "takes").iterdir())
    assert len(finished) == 3 and not (out / "index.json").exists()
    stamps = {p.name: p.stat().st_mtime_ns for p in finished}
    index = preprocess("folder", corpus, out, FAST)
    assert len(index["takes"]) == 8
    assert all((out / "takes" / name).stat().st_mtime_ns == stamp for name, stamp in stamps.items())
    slower = PreprocessSettings(fps=10.0, speech_encoder=None, text=False)
    with pytest.raises(InputFileError, match=r"other settings \(fps 15.0 -> 10.0\); use --force"):
        preprocess("folder", corpus, out, slower)  # runs trained on the cache could not resume
    assert all((out / "takes" / name).stat().st_mtime_ns == stamp for name, stamp in stamps.items())
    other = preprocess("folder", corpus, out, slower, force=True)
    assert other["takes"][0]["frames"] == 50  # other settings: every take made again


def test_a_corrupt_take_is_skipped_and_listed(corpus, tmp_path):
    root = tmp_path / "corpus"
    root.mkdir()
    for path in corpus.iterdir():
        os.symlink(path, root / path.name)
    broken = sorted(root.glob("*.bvh"))[2]
    broken.unlink()
    broken.write_text("HIERARCHY\nROOT Hips\n{\n")
    index = preprocess("folder", root, tmp_path / "cache", FAST)
    assert len(index["takes"]) == 7
    [skipped] = index["skipped"]
    assert skipped["name"] == broken.stem and "BVHError" in skipped["reason"]


def test_windows_with_seeds_and_labels(cache):
    settings = WindowSettings(clip_frames=30, stride=10, seed_frames=8, audio_features=("acoustic",))
    dataset = WindowDataset(cache, "train", settings)
    per_take = len(range(0, 75 - 30 + 1, 10))
    assert len(dataset) == 4 * per_take
    item = dataset[1]  # second window of the first take: clip frames 10..39, seed 2..9
    assert item["motion"].shape == (30, 52, 6) and item["seed"].shape == (8, 52, 6)
    assert item["audio"].shape == (30, 110) and bool(item["has_seed"])
    cache_view = Cache(cache)
    take = cache_view.takes("train")[0]
    raw = load_file(cache / take["file"])["motion"]
    statistics = cache_view.statistics
    expected_seed = (raw[2:10] - statistics["motion_mean"]) / statistics["motion_std"]
    np.testing.assert_allclose(item["seed"].numpy(), expected_seed, atol=1e-5)
    assert item["emotion"].item() == cache_view.label_names().index(take["emotion"])
    assert not bool(dataset[0]["has_seed"]) and item["mask"].all()


def test_variable_length_masks_are_proportional_and_reproducible(cache):
    settings = WindowSettings(clip_frames=60, stride=5, seed_frames=0, variable_length=True, min_fraction=0.3,
                              audio_features=())
    dataset = WindowDataset(cache, "train", settings, seed=3)
    kept = [int(dataset[i]["mask"].sum()) for i in range(len(dataset))]
    assert min(kept) >= 18 and max(kept) <= 60 and len(set(kept)) > 3
    assert all(bool(dataset[i]["mask"][:k].all()) for i, k in enumerate(kept))
    assert kept == [int(dataset[i]["mask"].sum()) for i in range(len(dataset))]
    dataset.set_epoch(1)
    assert kept != [int(dataset[i]["mask"].sum()) for i in range(len(dataset))]


def test_semantic_scores_cover_the_spans(tmp_path):
    path = tmp_path / "take.txt"
    path.write_text("beat\t0.2\t0.5\t0.3\t0.7\tword\nbeat\t0.4\t0.9\t0.5\t0.9\tother\nbad line\n")
    scores = semantic_scores(path, 10.0, 12)
    np.testing.assert_allclose(scores, [0, 0, .7, .7, .9, .9, .9, .9, .9, .9, 0, 0], atol=1e-6)


def test_cli_preprocess_prints_a_summary(corpus, tmp_path, capsys):
    code = main(["preprocess", "--dataset", "folder", "--root", str(corpus), "--out", str(tmp_path / "c"),
                 "--speech-encoder", "none", "--no-text", "--fps", "15"])
    assert code == 0
    assert "cached 8 takes (4 test, 4 train) at 15 fps" in capsys.readouterr().out


def link(source, target):
    target.parent.mkdir(parents=True, exist_ok=True)
    os.symlink(source, target)


@pytest.mark.slow
def test_real_zeggs_pair_as_a_folder_corpus_with_whisper_features(data_dir, tmp_path):
    root = tmp_path / "zeggs"
    link(data_dir / "zeggs" / "067_Speech_2_x_1_0_30fps.bvh", root / "067_Speech_2.bvh")
    link(data_dir / "zeggs" / "067_Speech_2_x_1_0.wav", root / "067_Speech_2.wav")
    (root / "labels.csv").write_text("name,emotion,split\n067_Speech_2,neutral,train\n")
    settings = PreprocessSettings(fps=20.0, text=False)
    index = preprocess("folder", root, tmp_path / "cache", settings)
    [take] = index["takes"]
    assert take["frames"] == round(68.833 * 20)  # motion and audio trimmed to their common length
    assert index["features"]["motion"] == [75, 6] and index["features"]["speech"] == [384]
    arrays = load_file(tmp_path / "cache" / take["file"])
    assert np.isfinite(arrays["speech"]).all() and arrays["speech"].std() > 0.01


@pytest.mark.slow
def test_beat2_npz_wav_and_textgrid(data_dir, tmp_path):
    root = tmp_path / "beat2"
    link(data_dir / "beat" / "2_scott_0_1_1_beat2_smplx.npz", root / "smplxflame_30" / "2_scott_0_1_1.npz")
    link(data_dir / "beat" / "2_scott_0_1_1.wav", root / "wave16k" / "2_scott_0_1_1.wav")
    link(data_dir / "beat" / "2_scott_0_1_1.TextGrid", root / "textgrid" / "2_scott_0_1_1.TextGrid")
    (root / "train_test_split.csv").write_text("id,type\n2_scott_0_1_1,train\n")
    index = preprocess("beat2", root, tmp_path / "cache", PreprocessSettings(fps=15.0, speech_encoder=None))
    [take] = index["takes"]
    assert take["emotion"] == "neutral" and take["frames"] == round(1906 / 30 * 15)  # motion ends first
    assert index["features"]["motion"] == [55, 6] and index["features"]["text"] == [385]
    text = load_file(tmp_path / "cache" / take["file"])["text"]
    assert 0.1 < text[:, -1].mean() < 0.9  # both words and silences


def test_bandai_clips_are_motion_only(data_dir, tmp_path):
    index = preprocess("bandai", data_dir / "bandai_namco_motion1", tmp_path / "cache",
                       PreprocessSettings(fps=15.0, speech_encoder=None, text=False))
    assert len(index["takes"]) == 14 and set(index["features"]) == {"motion", "semantic"}
    assert {t["emotion"] for t in index["takes"]} == {"normal", "happy", "sad", "angry"}
    assert index["features"]["motion"] == [21, 6]  # joint_Root dropped: Hips carries the path


def test_synthetic_beat_layout_through_the_beat_loader(tmp_path):
    write_corpus(tmp_path / "beat", takes=16, seconds=4, seed=0, layout="beat", fps=60)
    index = preprocess("beat", tmp_path / "beat", tmp_path / "cache",
                       PreprocessSettings(fps=15.0, speech_encoder=None, text=False))
    assert len(index["takes"]) == 16 and index["features"]["motion"] == [47, 6]
    assert {t["split"] for t in index["takes"]} >= {"train"}
    assert {t["emotion"] for t in index["takes"]} == {"neutral", "happiness", "anger", "sadness"}
    semantic = [load_file(tmp_path / "cache" / t["file"])["semantic"] for t in index["takes"]]
    assert all(s.max() == pytest.approx(0.5) for s in semantic)


def test_an_option_the_dataset_does_not_have_is_one_clear_line(corpus, tmp_path, capsys):
    code = main(["preprocess", "--dataset", "folder", "--root", str(corpus), "--out", str(tmp_path / "c"),
                 "--speakers", "2,4"])
    assert code == 2
    err = capsys.readouterr().err
    assert "has no option speakers" in err and "require_audio" in err


@pytest.mark.slow
def test_two_workers_make_the_same_cache_as_one(corpus, tmp_path):
    one = preprocess("folder", corpus, tmp_path / "one", FAST)
    two = preprocess("folder", corpus, tmp_path / "two", FAST, workers=2)
    assert one["takes"] == two["takes"]
    for take in one["takes"]:
        a, b = load_file(tmp_path / "one" / take["file"]), load_file(tmp_path / "two" / take["file"])
        assert all(np.array_equal(a[k], b[k]) for k in a)
