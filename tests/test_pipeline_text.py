"""A text-conditioned model end to end: transcripts and offline recognition through the pipeline and CLI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import soundfile

from ohgesture.cli import main
from ohgesture.config import load_config
from ohgesture.data.preprocess import PreprocessSettings, preprocess
from ohgesture.data.synthetic import SAMPLE_RATE, write_corpus
from ohgesture.features.asr import transcribe
from ohgesture.features.audio import load_audio
from ohgesture.features.text import write_json
from ohgesture.motion import read_bvh
from ohgesture.pipeline import GesturePipeline
from ohgesture.train import Trainer
from ohgesture.training_config import TrainConfig

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
SECONDS = 8.0


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    """Synthetic takes with their JSON transcripts, as MiniLM vectors per frame beside the acoustics."""
    corpus = tmp_path_factory.mktemp("corpus")
    write_corpus(corpus, takes=6, seconds=6, seed=5)
    cache = tmp_path_factory.mktemp("cache")
    preprocess("folder", corpus, cache, PreprocessSettings(fps=15.0, speech_encoder=None, text=True))
    return cache


def trained(cache: Path, out: Path, *overrides: str) -> GesturePipeline:
    config = load_config(TrainConfig, CONFIGS / "ohgesture_tiny.yaml",
                         ["train.steps=20", "train.batch_size=8", *overrides])
    Trainer(config, cache, out).fit()
    return GesturePipeline.from_pretrained(out / "checkpoint")


@pytest.fixture(scope="module")
def pipe(cache, tmp_path_factory) -> GesturePipeline:
    """Tiny OHGesture trained briefly with the transcript."""
    return trained(cache, tmp_path_factory.mktemp("run"), "data.text=true")


@pytest.fixture(scope="module")
def speech(data_dir) -> np.ndarray:
    """The first seconds of the real ZEGGS speech, which the recogniser can read."""
    return load_audio(data_dir / "zeggs" / "067_Speech_2_x_1_0.wav")[: int(SECONDS * SAMPLE_RATE)]


@pytest.fixture(scope="module")
def words(speech):
    return transcribe(speech)


def test_a_config_without_text_ignores_the_caches_transcripts(cache, speech, tmp_path):
    plain = trained(cache, tmp_path / "run", "train.steps=2")
    assert not plain.record["text"] and plain.record["dims"]["text_dim"] == 0 and plain.model.text is None
    assert plain(speech, steps=2).num_frames == round(SECONDS * plain.fps)


def test_the_transcript_conditions_the_motion(pipe, speech, words, tmp_path):
    assert pipe.record["text"] and len(words) >= 5
    write_json(words, tmp_path / "talk.json")
    with_text = pipe(speech, tmp_path / "talk.json", emotion="neutral", steps=4, seed=3)
    without = pipe(speech, emotion="neutral", steps=4, seed=3)
    assert with_text.num_frames == without.num_frames == round(SECONDS * pipe.fps)
    assert not np.allclose(with_text.rotations, without.rotations, atol=1e-4)
    again = pipe(speech, tmp_path / "talk.json", emotion="neutral", steps=4, seed=3)
    assert np.array_equal(with_text.rotations, again.rotations)


def test_offline_recognition_is_the_same_as_its_transcript(pipe, speech, words, tmp_path):
    write_json(words, tmp_path / "recognised.json")
    recognised = pipe(speech, asr=True, emotion="anger", steps=4, seed=1)
    from_file = pipe(speech, tmp_path / "recognised.json", emotion="anger", steps=4, seed=1)
    np.testing.assert_array_equal(recognised.rotations, from_file.rotations)


def test_generate_command_with_a_transcript_and_with_asr(pipe, speech, words, tmp_path, capsys):
    soundfile.write(tmp_path / "talk.wav", speech, SAMPLE_RATE)
    write_json(words, tmp_path / "talk.json")
    common = ["generate", "--checkpoint", str(pipe.directory), "--audio", str(tmp_path / "talk.wav"),
              "--emotion", "happiness", "--steps", "3"]
    assert main([*common, "--transcript", str(tmp_path / "talk.json"), "--out", str(tmp_path / "a.bvh")]) == 0
    assert main([*common, "--asr", "--out", str(tmp_path / "b.bvh")]) == 0
    a, b = read_bvh(tmp_path / "a.bvh"), read_bvh(tmp_path / "b.bvh")
    assert a.num_frames == b.num_frames == round(SECONDS * pipe.fps)
    np.testing.assert_allclose(a.rotations, b.rotations, atol=1e-4)  # BVH text keeps 6 decimals
    (tmp_path / "broken.json").write_text('{"words": [{"text": "hi", "start": "soon"}]}')
    broken = [*common, "--transcript", str(tmp_path / "broken.json"), "--out", str(tmp_path / "c.bvh")]
    capsys.readouterr()
    assert main(broken) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "broken.json" in error[0]
    assert not (tmp_path / "c.bvh").exists()
