"""Look-ahead streaming learns: a tiny OHGesture trained with ``data.audio_lookahead`` and streamed
with the audio half a second ahead keeps its strokes on the syllables of unseen speech.

The corpus, the onsets and the judgement are those of tests/test_learning.py: BeatAlign (Gaussian of
0.1 s) of each held-out take's motion against the stressed-syllable onsets it was built from, and
against every other take's; the model has learnt the timing when its own speech scores clearly more.
Here the motion is what a live stream hands out: pushes of 0.1 s, a clip every 8 frames seeing the
audio 0.5 s past what it emits and none after, its first 8 frames inpainted to those already sent.
Measured (2026-12-15, the checkpoint this test trains): 0.634 on its own speech vs 0.576 on other
speech; the first layout, which cross-faded every frame handed out from the previous clip, scored
0.548 vs 0.535 (docs/streaming.md has why and the other layouts tried).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_learning import SIGMA, cache, corpus, stroke_onsets, two_threads  # noqa: F401 (fixtures)

from ohgesture.config import load_config
from ohgesture.features.audio import load_audio
from ohgesture.metrics import beat_align, motion_beats
from ohgesture.pipeline import GesturePipeline, concatenate
from ohgesture.streaming import GestureStream, stream_modes
from ohgesture.train import Trainer
from ohgesture.training_config import TrainConfig

pytestmark = pytest.mark.slow

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
PUSH = 1600  # 0.1 s at 16 kHz


def streamed(pipe: GesturePipeline, audio: np.ndarray, emotion: str, seed: int):
    stream = GestureStream(pipe, mode="lookahead", lookahead=0.5, emotion=emotion, steps=10, seed=seed)
    chunks = []
    for first in range(0, len(audio), PUSH):
        chunks += stream.push(audio[first : first + PUSH])
    return concatenate(chunks + stream.end())


def test_lookahead_stream_keeps_the_timing_of_unseen_speech(cache, corpus, tmp_path):  # noqa: F811
    config = load_config(TrainConfig, CONFIGS / "ohgesture_tiny.yaml", ["data.audio_lookahead=0.5"])
    Trainer(config, cache.folder, tmp_path).fit()
    pipe = GesturePipeline.from_pretrained(tmp_path / "checkpoint")
    assert stream_modes(pipe) == ["exact", "lookahead"]
    takes = cache.takes("val") + cache.takes("test")
    names = [take["name"] for take in takes]
    onsets = stroke_onsets(names, [path.stem for path in sorted(corpus.glob("*.bvh"))])
    beats = []
    for take in takes:
        audio = load_audio(corpus / f"{take['name']}.wav")
        motion = streamed(pipe, audio, take["emotion"], seed=0)
        assert motion.num_frames == round(len(audio) / 16000 * pipe.fps)
        beats.append(motion_beats(motion.global_positions(), pipe.fps))
    pairs = [(a, b) for a in range(len(takes)) for b in range(len(takes))]
    scores = {(a, b): beat_align(onsets[b], beats[a], SIGMA) for a, b in pairs}
    own = np.mean([s for (a, b), s in scores.items() if a == b])
    other = np.mean([s for (a, b), s in scores.items() if a != b])
    assert own > other + 0.03, f"BeatAlign {own:.3f} on its own speech, {other:.3f} on other speech"
