"""Transcripts (every TextGrid/JSON/TSV in the shared data), writers, bad input, per-frame text features."""

from __future__ import annotations

import itertools
import json
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
import soundfile

from ohgesture.errors import ConfigError, TranscriptError
from ohgesture.features.cache import FeatureCache
from ohgesture.features.text import (
    Word,
    cached_word_vectors,
    clip_words,
    load_text_encoder,
    read_transcript,
    spread_over_frames,
    text_features,
    token_chunks,
    write_json,
    write_textgrid,
)

BEAT_TAKES = ["2_scott_0_1_1", "2_scott_0_2_2", "2_scott_0_3_3"]


def long_textgrid_labels(path: Path, tier: str) -> list[str]:
    """The non-empty interval labels of one tier of a long-format TextGrid, read with a regex."""
    text = path.read_text()
    body = text.split(f'name = "{tier}"', 1)[1].split("item [", 1)[0]
    return [label for label in re.findall(r'text = "(.*)"', body) if label.strip()]


def assert_sorted_inside(words: list[Word], duration: float) -> None:
    assert all(0 <= w.start <= w.end <= duration + 1e-3 for w in words)
    assert all(a.start <= b.start for a, b in itertools.pairwise(words))


@pytest.mark.parametrize("take", BEAT_TAKES)
def test_beat_textgrid_words_tier_ends_at_the_audio(data_dir: Path, take: str) -> None:
    path = data_dir / "beat" / f"{take}.TextGrid"
    words = read_transcript(path)
    audio_duration = soundfile.info(str(data_dir / "beat" / f"{take}.wav")).duration
    assert [w.text for w in words] == long_textgrid_labels(path, "words")
    assert_sorted_inside(words, audio_duration)
    xmax = float(re.search(r"xmax = ([\d.]+)", path.read_text())[1])
    assert xmax == pytest.approx(audio_duration, abs=1e-3)


def test_beat_textgrid_with_its_audio_needs_no_clipping(data_dir: Path) -> None:
    samples, rate = soundfile.read(str(data_dir / "beat" / "2_scott_0_2_2.wav"), dtype="float32")
    assert rate == 16000
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        words = read_transcript(data_dir / "beat" / "2_scott_0_2_2.TextGrid", audio=samples)
    assert words == read_transcript(data_dir / "beat" / "2_scott_0_2_2.TextGrid")


def test_short_format_textgrid_with_crlf(data_dir: Path) -> None:
    words = read_transcript(data_dir / "praatio_speech" / "mary.TextGrid")
    assert [w.text for w in words] == ["mary", "rolled", "the", "barrel"]
    assert words[0] == Word("mary", 0.3154201182247563, 0.6755499913498981)
    assert words[-1].end == 1.5182538944627297


def test_utf16_textgrid_as_praat_writes_it(data_dir: Path, tmp_path: Path) -> None:
    source = data_dir / "praatio_speech" / "mary.TextGrid"
    path = tmp_path / "mary16.TextGrid"
    path.write_bytes(source.read_text(encoding="utf-8").encode("utf-16"))
    assert read_transcript(path) == read_transcript(source)


def test_word_tier_is_chosen_by_name_over_the_phrase_tier(data_dir: Path) -> None:
    words = read_transcript(data_dir / "praatio_speech" / "bobby_words.TextGrid")
    assert [w.text for w in words] == ["BOBBY", "RIPPED", "THE", "LEDGER"]


def test_first_interval_tier_when_none_is_named_words(data_dir: Path) -> None:
    path = data_dir / "praatio_speech" / "bobby_phones.TextGrid"
    assert [w.text for w in read_transcript(path)] == long_textgrid_labels(path, "phone")


def test_gentle_json_skips_words_not_found_in_audio(data_dir: Path) -> None:
    folder = data_dir / "diffusestylegesture_tts"
    entries = json.loads((folder / "tts_align.txt").read_text())["words"]
    found = [e for e in entries if e["case"] == "success"]
    words = read_transcript(folder / "tts_align.txt")
    assert [(w.text, w.start, w.end) for w in words] == [(e["word"], e["start"], e["end"]) for e in found]
    spoken = [re.sub(r"\W+$", "", token) for token in (folder / "tts.txt").read_text().split()]
    assert [w.text for w in words] == [token for token in spoken if token != "TTS"]


def test_tsv_rows_carry_the_gentle_times_shifted_by_the_missing_word(data_dir: Path) -> None:
    """DiffuseStyleGesture's TSV pairs the aligned times with the transcript words in order, so every
    word after the unaligned "TTS" has its successor's time; the reader keeps the file as written."""
    folder = data_dir / "diffusestylegesture_tts"
    rows = [line.split() for line in (folder / "tts_align_process.tsv").read_text().splitlines()]
    words = read_transcript(folder / "tts_align_process.tsv")
    assert [w.text for w in words] == [row[2] for row in rows]
    gentle = read_transcript(folder / "tts_align.txt")
    assert [(w.start, w.end) for w in words] == [(g.start, g.end) for g in gentle[: len(rows)]]


def test_tsv_with_header_and_tabs(tmp_path: Path) -> None:
    path = tmp_path / "words.tsv"
    path.write_text("start\tend\tword\n0.5\t0.9\tgood\n0.1\t0.4\tvery\n\n1.0\t1.2\t<sil>\n")
    assert read_transcript(path) == [Word("very", 0.1, 0.4), Word("good", 0.5, 0.9)]


def test_silence_labels_are_left_out(tmp_path: Path) -> None:
    path = tmp_path / "words.json"
    labels = ["", "sil", "<SIL>", "sp", "hello"]
    entries = [{"text": text, "start": i, "end": i + 1} for i, text in enumerate(labels)]
    path.write_text(json.dumps({"words": entries}))
    assert read_transcript(path) == [Word("hello", 4.0, 5.0)]


@pytest.mark.parametrize("take", BEAT_TAKES)
def test_textgrid_round_trip(data_dir: Path, tmp_path: Path, take: str) -> None:
    words = read_transcript(data_dir / "beat" / f"{take}.TextGrid")
    duration = soundfile.info(str(data_dir / "beat" / f"{take}.wav")).duration
    write_textgrid(words, tmp_path / "out.TextGrid", duration)
    assert read_transcript(tmp_path / "out.TextGrid") == words


def test_json_round_trip(data_dir: Path, tmp_path: Path) -> None:
    words = read_transcript(data_dir / "praatio_speech" / "mary.TextGrid")
    write_json(words, tmp_path / "words.json")
    assert read_transcript(tmp_path / "words.json") == words
    assert [p.name for p in tmp_path.iterdir()] == ["words.json"]


def test_writers_replace_an_existing_file(tmp_path: Path) -> None:
    path = tmp_path / "words.TextGrid"
    write_textgrid([Word("one", 0.0, 1.0)], path, 2.0)
    write_textgrid([Word("two", 0.5, 1.5)], path, 2.0)
    assert read_transcript(path) == [Word("two", 0.5, 1.5)]


def test_clip_words_warns_and_cuts_at_the_end() -> None:
    words = [Word("a", 0.0, 1.0), Word("b", 1.5, 2.5), Word("c", 3.0, 3.5)]
    with pytest.warns(UserWarning, match="runs past the audio"):
        clipped = clip_words(words, 2.0)
    assert clipped == [Word("a", 0.0, 1.0), Word("b", 1.5, 2.0)]


def test_clip_words_trims_rounding_silently() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert clip_words([Word("a", 0.0, 2.0004)], 2.0) == [Word("a", 0.0, 2.0)]


def test_transcript_longer_than_given_audio_is_clipped(data_dir: Path) -> None:
    with pytest.warns(UserWarning, match="runs past the audio"):
        words = read_transcript(data_dir / "beat" / "2_scott_0_1_1.TextGrid", audio=np.zeros(16000 * 10))
    assert words and max(w.end for w in words) <= 10.0


@pytest.mark.parametrize(
    ("name", "content", "problem", "line"),
    [
        ("bad.json", '{"words": [\n{"text": "a", "start": 0, "end": 1},\n]}', "not valid JSON", 3),
        ("bad.json", '{"words": [{"text": "a", "start": 0}]}', 'word 1 \\("a"\\) needs numeric', None),
        ("bad.json", '{"words": [{"text": "a", "start": "0", "end": 1}]}', "needs numeric", None),
        ("bad.json", '{"segments": []}', 'needs a "words" list', None),
        ("bad.json", '{"words": [{"start": 0, "end": 1}]}', 'has no "text"', None),
        ("bad.json", '{"words": [{"text": "a", "start": 2, "end": 1}]}', "ends \\(1.0\\) before", None),
        ("bad.tsv", "0.0 0.5 a\n0.5 b\n", "expected 'start end word'", 2),
        ("bad.tsv", "0.0 0.5 a\n-0.5 0.2 b\n", "negative time", 2),
        ("bad.tsv", "0.0 0.5 a\n0.5 nan b\n", "not a finite number", 2),
        ("bad.tsv", "start end word\n1.0 0.5 a\n", "before it starts", 2),
        ("bad.TextGrid", "hello\n", "not a valid TextGrid", None),
        ("bad.TextGrid", "", "not a valid TextGrid", None),
        ("words.txt", "hello there\n", "give the audio", None),
        ("commas.tsv", "0,0\t0,5\thello\n0,5\t1,0\tthere\n", "decimal comma", 1),
        ("commas.txt", "0.0 0.5 hello\n0,5 1,0 there\n", "decimal comma", 2),
        ("bad.tsv", "0.0 0.5 a\n0.5 1.0\n", "no word", 2),
        ("bad.tsv", "0.0 0.5 a\n0.5 1e9 b\n", "no recording is that long", 2),
        ("list.json", '[{"text": "a", "start": 0, "end": 1}]', 'needs a "words" list, found a list', None),
        ("words.json", "hello there", "not valid JSON", 1),
        ("empty.TextGrid", None, "has no words", None),
        ("absurd.TextGrid", 1e12, "ends at 1e\\+12 s: no recording is that long", None),
    ],
)
def test_bad_transcripts(tmp_path: Path, name: str, content: str | float | None, problem: str,
                         line: int | None) -> None:
    path = tmp_path / name
    path.write_text(content if isinstance(content, str) else one_tier_textgrid(content))
    with pytest.raises(TranscriptError, match=problem) as caught:
        read_transcript(path)
    assert caught.value.path == path and caught.value.line == line
    assert str(caught.value).startswith(str(path))


def one_tier_textgrid(xmax: float | None) -> str:
    """A long-format TextGrid with one tier "words": a word "hello" ending at ``xmax``, or (None) one
    empty interval, that is no words at all."""
    end, label = (2.0, "") if xmax is None else (xmax, "hello")
    lines = ['File type = "ooTextFile"', 'Object class = "TextGrid"', "", "xmin = 0", f"xmax = {end}",
             "tiers? <exists>", "size = 1", "item []:", "item [1]:", 'class = "IntervalTier"',
             'name = "words"', "xmin = 0", f"xmax = {end}", "intervals: size = 1", "intervals [1]:",
             "xmin = 0", f"xmax = {end}", f'text = "{label}"']
    return "\n".join(lines) + "\n"


def test_truncated_textgrid(data_dir: Path, tmp_path: Path) -> None:
    path = tmp_path / "cut.TextGrid"
    path.write_bytes((data_dir / "beat" / "2_scott_0_1_1.TextGrid").read_bytes()[:700])
    with pytest.raises(TranscriptError, match="not a valid TextGrid"):
        read_transcript(path)


def test_reversed_interval_in_textgrid(tmp_path: Path) -> None:
    path = tmp_path / "reversed.TextGrid"
    write_textgrid([Word("hi", 0.5, 1.5)], path, 2.0)
    path.write_text(path.read_text().replace("xmin = 0.5", "xmin = 1.7"))
    with pytest.raises(TranscriptError, match="not a valid TextGrid"):
        read_transcript(path)


def test_missing_file_directory_and_binary(tmp_path: Path) -> None:
    with pytest.raises(TranscriptError, match="file not found"):
        read_transcript(tmp_path / "absent.json")
    with pytest.raises(TranscriptError, match="is a directory"):
        read_transcript(tmp_path)
    (tmp_path / "binary.tsv").write_bytes(b"\xff\xfe\x00\xd8garbage")
    with pytest.raises(TranscriptError, match="not UTF-8"):
        read_transcript(tmp_path / "binary.tsv")


def test_spread_over_frames_worked_by_hand() -> None:
    words = [Word("a", 0.0, 0.5), Word("b", 0.5, 1.0), Word("c", 1.5, 2.0)]
    vectors = np.array([[1.0, 0.0], [0.0, 1.0], [2.0, 2.0]], np.float32)
    features = spread_over_frames(words, vectors, fps=10, num_frames=25)
    expected = np.zeros((25, 3), np.float32)
    expected[0:5] = [1, 0, 0]
    expected[5:10] = [0, 1, 0]
    expected[10:15] = [0, 0, 1]
    expected[15:20] = [2, 2, 0]
    expected[20:25] = [0, 0, 1]
    np.testing.assert_array_equal(features, expected)


def test_spread_over_frames_respects_rounded_boundaries_and_the_frame_count() -> None:
    features = spread_over_frames([Word("a", 0.15, 0.3)], np.ones((1, 1), np.float32), fps=20, num_frames=4)
    assert features[:, 0].tolist() == [0, 0, 0, 1]  # 0.15 s is frame 3 at 20 fps; frames 4-5 are cut off
    assert spread_over_frames([], np.zeros((0, 4), np.float32), 30, 7).tolist() == [[0, 0, 0, 0, 1]] * 7


def test_token_chunks() -> None:
    assert token_chunks([3, 3, 3], 6) == [range(0, 2), range(2, 3)]
    assert token_chunks([2, 9, 1], 4) == [range(0, 1), range(1, 2), range(2, 3)]
    assert token_chunks([], 4) == []


def test_text_off_gives_none() -> None:
    assert text_features([Word("hello", 0.0, 1.0)], 30, 30, model=None) is None


def test_unknown_text_model_directory(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not a transformers model directory"):
        text_features([Word("hello", 0.0, 1.0)], 30, 30, model=tmp_path)


@pytest.fixture(scope="module")
def minilm():
    import torch

    torch.set_num_threads(1)
    return load_text_encoder()


@pytest.mark.parametrize("fps", [15, 20, 30])
def test_minilm_features_on_a_beat_take(
    data_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, minilm, fps: int
) -> None:
    monkeypatch.setenv("OHGESTURE_CACHE", str(tmp_path))
    words = read_transcript(data_dir / "beat" / "2_scott_0_1_1.TextGrid")
    num_frames = int(soundfile.info(str(data_dir / "beat" / "2_scott_0_1_1.wav")).duration * fps)
    features = text_features(words, fps, num_frames)
    assert features.shape == (num_frames, minilm.dim + 1) and features.dtype == np.float32
    times = np.arange(num_frames) / fps
    spoken = np.zeros(num_frames, bool)
    for word in words:
        spoken |= (times >= word.start - 1e-9) & (times < word.end - 1e-9)
    np.testing.assert_array_equal(features[:, -1], (~spoken).astype(np.float32))
    assert np.all(features[~spoken, :-1] == 0) and np.all(np.abs(features[spoken, :-1]).sum(axis=1) > 0)


def test_word_vector_is_the_mean_of_its_subtokens(minilm) -> None:
    import torch

    encoded = minilm.tokenizer("DiffuseStyleGesture", return_tensors="pt")
    with torch.inference_mode():
        hidden = minilm.model(**encoded).last_hidden_state[0].numpy()  # (L, D), [CLS] ... [SEP]
    assert hidden.shape[0] > 3
    pooled = minilm.word_vectors(["DiffuseStyleGesture"])[0]
    np.testing.assert_allclose(pooled, hidden[1:-1].mean(axis=0), atol=1e-5)


def test_long_transcripts_are_cut_at_word_boundaries(data_dir: Path, minilm) -> None:
    texts = [w.text for take in BEAT_TAKES for w in read_transcript(data_dir / "beat" / f"{take}.TextGrid")]
    counts = [len(ids) for ids in minilm.tokenizer(texts, add_special_tokens=False)["input_ids"]]
    chunks = token_chunks(counts, minilm.max_tokens - 2)
    assert len(chunks) >= 2
    vectors = minilm.word_vectors(texts)
    first = chunks[0]
    alone = minilm.word_vectors(texts[first.start : first.stop])
    np.testing.assert_allclose(vectors[first.start : first.stop], alone, atol=1e-4)
    assert np.isfinite(vectors).all() and vectors.shape == (len(texts), minilm.dim)


def test_word_vectors_are_cached_by_content(tmp_path: Path, minilm) -> None:
    cache = FeatureCache(tmp_path)
    first = cached_word_vectors(minilm, ["good", "morning"], cache)
    files = list(tmp_path.rglob("*.npy"))
    assert len(files) == 1
    np.testing.assert_array_equal(np.load(files[0]), first)
    np.testing.assert_array_equal(cached_word_vectors(minilm, ["good", "morning"], cache), first)
    cached_word_vectors(minilm, ["good", "evening"], cache)
    cached_word_vectors(minilm, ["goodmorning"], cache)
    assert len(list(tmp_path.rglob("*.npy"))) == 3


def test_features_use_the_cache_folder_from_the_environment(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, minilm
) -> None:
    monkeypatch.setenv("OHGESTURE_CACHE", str(tmp_path))
    words = [Word("hello", 0.0, 0.5), Word("world", 0.5, 1.0)]
    first = text_features(words, 20, 20)
    assert len(list(tmp_path.rglob("*.npy"))) == 1
    np.testing.assert_array_equal(text_features(words, 20, 20), first)
