"""Live streaming in the library: GestureStream's exact mode equals the offline pipeline bit for bit,
however the audio is cut into pushes; frames handed out never depend on audio not yet pushed; the
look-ahead mode hands them out half a second behind the audio; memory stays flat over 10 minutes;
resampled input does not depend on the cuts; bad use is refused."""

from __future__ import annotations

import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from ohgesture.config import load_config
from ohgesture.data.preprocess import PreprocessSettings, preprocess
from ohgesture.data.synthetic import SAMPLE_RATE, synthesize_take, write_corpus
from ohgesture.errors import OhgestureError
from ohgesture.pipeline import GesturePipeline, concatenate
from ohgesture.streaming import GestureStream, stream_modes
from ohgesture.train import Trainer
from ohgesture.training_config import TrainConfig

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
CONTROLS = {"emotion": "happiness", "steps": 2, "seed": 5}


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    root = tmp_path_factory.mktemp("corpus")
    write_corpus(root, takes=6, seconds=5, seed=4)
    out = tmp_path_factory.mktemp("cache")
    preprocess("folder", root, out, PreprocessSettings(fps=15.0, speech_encoder=None, text=False))
    return out


def trained(cache, tmp_path_factory, name: str, *overrides: str) -> GesturePipeline:
    config = load_config(TrainConfig, CONFIGS / f"{name}_tiny.yaml",
                         ["train.steps=4", "train.batch_size=8", *overrides])
    out = tmp_path_factory.mktemp(name)
    Trainer(config, cache, out).fit()
    return GesturePipeline.from_pretrained(out / "checkpoint")


@pytest.fixture(scope="module")
def pipe(cache, tmp_path_factory):
    return trained(cache, tmp_path_factory, "ohgesture")


@pytest.fixture(scope="module")
def ahead(cache, tmp_path_factory):
    """OHGesture trained with half its windows' audio hidden after a random frame."""
    return trained(cache, tmp_path_factory, "ohgesture", "data.audio_lookahead=0.5")


@pytest.fixture(scope="module")
def emog(cache, tmp_path_factory):
    """EMoG, whose clips continue by inpainting the shared frames (its tiny network is slow on CPU)."""
    return trained(cache, tmp_path_factory, "emog", "train.steps=1", "train.batch_size=4")


@pytest.fixture(scope="module")
def speech():
    return synthesize_take(30, seconds=9.7, seed=12).audio  # (N,) float32 at 16 kHz


def pushed(stream: GestureStream, pcm: np.ndarray, sizes) -> list:
    """Push ``pcm`` in pieces of the given sizes (cycled), then end; all chunks, checked to follow on."""
    chunks, first = [], 0
    for size in sizes:
        if first >= len(pcm):
            break
        chunks += stream.push(pcm[first : first + size])
        first += size
    while first < len(pcm):
        chunks += stream.push(pcm[first : first + sizes[-1]])
        first += sizes[-1]
    chunks += stream.end()
    assert sum(c.num_frames for c in chunks) == stream.frames
    return chunks


def test_exact_stream_equals_the_sequential_offline_call_however_the_audio_is_pushed(pipe, speech):
    offline = pipe(speech, schedule="sequential", **CONTROLS)
    rng = np.random.default_rng(0)
    ragged = [0, 1, 1, 7, 0, *rng.integers(0, 9000, 40).tolist(), 16000]
    for sizes in ([len(speech)], [4000], ragged):
        stream = GestureStream(pipe, **CONTROLS)
        chunks = pushed(stream, speech, sizes)
        assert stream.frames == round(len(speech) / SAMPLE_RATE * pipe.fps) == offline.num_frames
        streamed = concatenate(chunks)
        assert streamed.skeleton.names == offline.skeleton.names
        assert np.array_equal(streamed.rotations, offline.rotations)
        assert np.array_equal(streamed.root_positions, offline.root_positions)


def test_exact_stream_equals_the_sequential_offline_call_for_emog(emog, speech):
    audio = speech[: 5 * SAMPLE_RATE]
    offline = emog(audio, schedule="sequential", **CONTROLS)
    streamed = concatenate(pushed(GestureStream(emog, **CONTROLS), audio, [1, 0, 3333, 8000]))
    assert np.array_equal(streamed.rotations, offline.rotations)


def test_chunks_arrive_during_the_stream_about_one_clip_behind(pipe, speech):
    stream = GestureStream(pipe, **CONTROLS)
    behind = []
    for first in range(0, len(speech), 1600):
        stream.push(speech[first : first + 1600])
        heard = round(min(first + 1600, len(speech)) / SAMPLE_RATE * pipe.fps)
        behind.append(heard - stream.frames)
    stream.end()
    # a clip is sampled once its features are final (2 s windows, 0.5 s of right context); the frames
    # before it go out then
    bound = 2 * pipe.clip_frames - pipe.overlap + round(2.5 * pipe.fps) + 1
    assert max(behind) <= bound
    assert behind[-1] < round(len(speech) / SAMPLE_RATE * pipe.fps)  # frames came before the end


def test_int16_pcm_is_the_float_signal_over_32768(pipe, speech):
    pcm = np.clip(np.round(speech * 32768), -32768, 32767).astype(np.int16)
    from_int = concatenate(pushed(GestureStream(pipe, **CONTROLS), pcm, [3000]))
    offline = pipe(pcm.astype(np.float32) / 32768, schedule="sequential", **CONTROLS)
    assert np.array_equal(from_int.rotations, offline.rotations)


def test_resampled_input_does_not_depend_on_how_it_is_cut(pipe, speech):
    import soxr

    rate = 44100
    pcm = soxr.resample(speech, SAMPLE_RATE, rate).astype(np.float32)
    whole = GestureStream(pipe, sample_rate=rate, **CONTROLS)
    one = concatenate(pushed(whole, pcm, [len(pcm)]))
    cut = GestureStream(pipe, sample_rate=rate, **CONTROLS)
    many = concatenate(pushed(cut, pcm, [1, 441, 5000, 12345]))
    assert whole.frames == cut.frames == round(len(pcm) / rate * pipe.fps)
    assert np.array_equal(one.rotations, many.rotations)


def test_bad_use_is_refused_with_a_clear_error(pipe, speech):
    assert stream_modes(pipe) == ["exact"]
    for rate in (0, -16000, 16000.5, "16000", 10_000_000):
        with pytest.raises(OhgestureError, match="sample_rate"):
            GestureStream(pipe, sample_rate=rate)
    with pytest.raises(OhgestureError, match="lookahead"):
        GestureStream(pipe, mode="lookahead")
    with pytest.raises(OhgestureError, match="mode"):
        GestureStream(pipe, mode="psychic")
    with pytest.raises(OhgestureError, match="lookahead is for"):
        GestureStream(pipe, lookahead=0.5)
    with pytest.raises(OhgestureError, match=r"unknown|emotion"):
        GestureStream(pipe, emotion="glee")
    stream = GestureStream(pipe)
    with pytest.raises(OhgestureError, match="mono"):
        stream.push(np.zeros((100, 2), np.float32))
    with pytest.raises(OhgestureError, match="int16"):
        stream.push(np.zeros(100, np.int32))
    with pytest.raises(OhgestureError, match="NaN"):
        stream.push(np.array([0.0, np.nan], np.float32))
    with pytest.raises(OhgestureError, match="numpy"):
        stream.push([0.0, 0.1])
    with pytest.raises(OhgestureError, match="before one motion frame"):
        GestureStream(pipe).end()
    stream.push(speech[:8000])
    stream.end()
    with pytest.raises(OhgestureError, match="ended"):
        stream.push(speech[:100])
    with pytest.raises(OhgestureError, match="ended"):
        stream.end()


def handed_out_by(stream: GestureStream, pcm: np.ndarray, upto: int, piece: int = 1000) -> np.ndarray:
    """The rotations handed out once the first ``upto`` samples have been pushed (in pieces)."""
    chunks = []
    for first in range(0, upto, piece):
        chunks += stream.push(pcm[first : min(first + piece, upto)])
    return concatenate(chunks).rotations


@pytest.mark.parametrize("mode", ["exact", "lookahead"])
def test_frames_handed_out_do_not_depend_on_audio_not_yet_pushed(ahead, speech, mode):
    upto = 8 * SAMPLE_RATE
    speech = speech[: upto + 12000]
    other = speech.copy()
    other[upto:] = np.random.default_rng(3).uniform(-0.5, 0.5, len(speech) - upto)
    streams = [GestureStream(ahead, mode=mode, **CONTROLS) for _ in range(2)]
    first = handed_out_by(streams[0], speech, upto)
    second = handed_out_by(streams[1], other, upto)
    assert len(first) > 0 and np.array_equal(first, second)
    rest = [concatenate(stream.push(pcm[upto:]) + stream.end()).rotations
            for stream, pcm in zip(streams, (speech, other), strict=True)]
    assert not np.array_equal(*rest)  # the later audio does matter to the later frames


def test_lookahead_hands_frames_out_half_a_second_behind_the_audio(ahead, speech):
    assert stream_modes(ahead) == ["exact", "lookahead"]
    stream = GestureStream(ahead, mode="lookahead", lookahead=0.5, **CONTROLS)
    lookahead = round(0.5 * ahead.fps)
    hop = max(lookahead, ahead.overlap)
    behind, chunks = [], []
    for first in range(0, len(speech), 800):
        chunks += stream.push(speech[first : first + 800])
        behind.append(round(min(first + 800, len(speech)) / SAMPLE_RATE * ahead.fps) - stream.frames)
    chunks += stream.end()
    assert stream.frames == round(len(speech) / SAMPLE_RATE * ahead.fps)
    assert max(behind) <= hop + lookahead + 1
    whole = GestureStream(ahead, mode="lookahead", lookahead=0.5, **CONTROLS)
    one = concatenate(pushed(whole, speech, [len(speech)]))
    assert np.array_equal(one.rotations, concatenate(chunks).rotations)  # however the audio arrives
    assert np.isfinite(one.rotations).all()


def test_the_longest_lookahead_fills_a_clip(ahead, speech):
    """A look-ahead clip holds the 8 frames it inpaints, the hop (max(L, 8)) it hands out and the L
    after: 8 + 2 L <= 40, so L is at most 16 frames (1.07 s at 15 fps), and that one still streams."""
    with pytest.raises(OhgestureError, match=r"between 0 and 1\.07 s"):
        GestureStream(ahead, mode="lookahead", lookahead=17 / 15)
    stream = GestureStream(ahead, mode="lookahead", lookahead=16 / 15, **CONTROLS)
    motion = concatenate(pushed(stream, speech[: 5 * SAMPLE_RATE], [4000]))
    assert stream.frames == motion.num_frames == 75 and np.isfinite(motion.rotations).all()


@pytest.mark.slow
def test_ten_minutes_streamed_keep_memory_flat(pipe):
    minute = synthesize_take(31, seconds=60.0, seed=13).audio
    stream = GestureStream(pipe, emotion="neutral", steps=2)
    tracemalloc.start()
    held = []
    for _ in range(10):
        for first in range(0, len(minute), 4000):
            stream.push(minute[first : first + 4000])  # the chunks are handed on, not kept
        held.append(tracemalloc.get_traced_memory()[0])
    stream.end()
    tracemalloc.stop()
    assert stream.frames == round(600 * pipe.fps)
    # what the stream holds after each minute: no growth beyond noise (a minute of samples is 3.8 MB)
    assert max(held[1:]) - held[0] < minute.nbytes / 8, held


def test_audio_lookahead_hides_the_audio_after_a_random_frame_of_some_windows(cache):
    from ohgesture.data.windows import WindowDataset, WindowSettings

    def windows(share: float) -> WindowDataset:
        settings = WindowSettings(clip_frames=40, stride=5, audio_features=("acoustic",),
                                  audio_lookahead=share)
        return WindowDataset(cache, "train", settings)

    def cut(masked: np.ndarray, audio: np.ndarray) -> int:
        changed = np.flatnonzero(np.any(masked != audio, axis=1))
        return int(changed[0]) if len(changed) else len(audio)

    plain, hidden = windows(0.0), windows(0.5)
    audio = [plain[i]["audio"].numpy() for i in range(len(plain))]
    cuts = []
    for index, whole in enumerate(audio):
        masked = hidden[index]["audio"].numpy()
        cuts.append(cut(masked, whole))
        assert np.array_equal(masked[: cuts[-1]], whole[: cuts[-1]]) and not masked[cuts[-1] :].any()
        assert np.array_equal(hidden[index]["motion"], plain[index]["motion"])
    assert cuts == [cut(hidden[i]["audio"].numpy(), audio[i]) for i in range(len(audio))]  # repeatable
    hidden.set_epoch(1)
    assert cuts != [cut(hidden[i]["audio"].numpy(), audio[i]) for i in range(len(audio))]  # drawn anew
    share = np.mean(np.array(cuts) < 40)
    assert 0.3 < share < 0.7 and len(set(cuts) - {40}) >= 6  # about half the windows, spread-out cuts
