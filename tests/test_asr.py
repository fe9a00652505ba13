"""Offline recognition (shipped Whisper tiny.en), alignment of known text, and ``ohgesture transcribe``."""

from __future__ import annotations

import itertools
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ohgesture.cli import main
from ohgesture.features.asr import transcribe
from ohgesture.features.audio import load_audio
from ohgesture.features.text import read_transcript
from ohgesture.features.words import Word, align_words, bare_word


def test_the_recogniser_does_not_import_the_transcript_readers():
    """asr.py and text.py share the Word type and the alignment through words.py, not each other."""
    code = "import sys, ohgesture.features.asr; print('ohgesture.features.text' in sys.modules)"
    shown = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert shown.stdout.strip() == "False"


def normalised_words(text: str) -> list[str]:
    return re.sub(r"[^a-z0-9']+", " ", text.lower()).split()


def word_error_rate(reference: list[str], hypothesis: list[str]) -> float:
    """Levenshtein distance over words (substitutions, insertions, deletions) / reference length."""
    previous = list(range(len(hypothesis) + 1))
    for i, ref in enumerate(reference, start=1):
        current = [i]
        for j, hyp in enumerate(hypothesis, start=1):
            current.append(min(previous[j] + 1, current[j - 1] + 1, previous[j - 1] + (ref != hyp)))
        previous = current
    return previous[-1] / len(reference)


def test_word_error_rate_by_hand() -> None:
    assert word_error_rate(["a", "b", "c"], ["a", "b", "c"]) == 0
    assert word_error_rate(["a", "b", "c"], ["a", "x", "c", "d"]) == pytest.approx(2 / 3)
    assert word_error_rate(["a", "b"], []) == 1


def test_bare_word() -> None:
    assert [bare_word(t) for t in [" all.", "-synthesized", "don't", "2023", "?!"]] == [
        "all",
        "synthesized",
        "don't",
        "2023",
        "",
    ]


def test_align_words_matched_and_misheard() -> None:
    heard = [Word("Hello,", 0.0, 0.5), Word("big", 0.6, 1.0), Word("wurld", 1.0, 1.4), Word("um", 1.5, 1.6)]
    aligned = align_words(["hello", "big", "world", "again"], heard, duration=3.0)
    assert aligned[:2] == [Word("hello", 0.0, 0.5), Word("big", 0.6, 1.0)]
    # "world again" was heard as "wurld um": the two share that span, 5 letters each.
    assert [(w.text, w.start, w.end) for w in aligned[2:]] == [
        ("world", 1.0, pytest.approx(1.3)),
        ("again", pytest.approx(1.3), 1.6),
    ]


def test_align_words_drops_extra_heard_words_and_fills_missed_ones_to_the_end() -> None:
    heard = [Word("a", 0.0, 0.5), Word("um", 0.5, 0.7), Word("b", 0.7, 1.0)]
    assert align_words(["a", "b"], heard, duration=2.0) == [Word("a", 0.0, 0.5), Word("b", 0.7, 1.0)]
    aligned = align_words(["a", "b", "end"], heard[:1] + heard[2:], duration=2.0)
    assert aligned[-1] == Word("end", 1.0, 2.0)


def test_align_words_gap_between_heard_words_is_shared_by_length() -> None:
    heard = [Word("one", 0.0, 1.0), Word("four", 4.0, 5.0)]
    aligned = align_words(["one", "to", "three", "four"], heard, duration=5.0)
    bounds = [t for w in aligned for t in (w.start, w.end)]
    assert bounds == pytest.approx([0, 1, 1, 1 + 3 * 2 / 7, 1 + 3 * 2 / 7, 4, 4, 5])


def test_align_words_with_nothing_heard_spreads_over_the_audio() -> None:
    aligned = align_words(["ab", "cd"], [], duration=2.0)
    assert aligned == [Word("ab", 0.0, 1.0), Word("cd", 1.0, 2.0)]


@pytest.fixture(scope="module")
def tts(data_dir: Path) -> tuple[np.ndarray, list[Word]]:
    audio = load_audio(data_dir / "diffusestylegesture_tts" / "tts.wav")
    return audio, transcribe(audio)


def test_recognition_of_the_tts_sentence(data_dir: Path, tts) -> None:
    audio, words = tts
    reference = normalised_words((data_dir / "diffusestylegesture_tts" / "tts.txt").read_text())
    hypothesis = normalised_words(" ".join(w.text for w in words))
    assert word_error_rate(reference, hypothesis) <= 0.25
    duration = len(audio) / 16000
    assert all(0 <= w.start <= w.end <= duration for w in words)
    assert all(a.start <= b.start for a, b in itertools.pairwise(words))


def test_recognised_times_agree_with_the_forced_alignment(data_dir: Path, tts) -> None:
    """Gentle's forced alignment of the same sentence is the reference for the words both contain once."""
    _, words = tts
    gentle = read_transcript(data_dir / "diffusestylegesture_tts" / "tts_align.txt")
    spoken = [w.text.lower() for w in gentle]
    reference = {text: w.start for text, w in zip(spoken, gentle, strict=True) if spoken.count(text) == 1}
    errors = [abs(w.start - reference[w.text.lower()]) for w in words if w.text.lower() in reference]
    assert len(errors) >= 12
    assert np.median(errors) < 0.2 and max(errors) < 1.0


def test_silence_gives_no_words() -> None:
    assert transcribe(np.zeros(16000 * 5, np.float32)) == []
    assert transcribe(np.zeros(0, np.float32)) == []


def test_plain_text_is_aligned_to_the_audio(data_dir: Path) -> None:
    folder = data_dir / "diffusestylegesture_tts"
    words = read_transcript(folder / "tts.txt", audio=folder / "tts.wav")
    assert [w.text for w in words] == [bare_word(t) for t in (folder / "tts.txt").read_text().split()]
    assert all(0 <= w.start <= w.end <= 9.3 for w in words)
    assert all(a.end <= b.start + 1e-9 for a, b in itertools.pairwise(words))
    gentle = {w.text: w for w in read_transcript(folder / "tts_align.txt")}
    assert abs(words[-1].start - gentle["video"].start) < 0.4


def test_cli_writes_json_and_textgrid_and_refuses_to_overwrite(
    data_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    wav = data_dir / "praatio_speech" / "bobby.wav"
    words = transcribe(load_audio(wav))
    assert [w.text.lower() for w in words] == ["bobby", "ripped", "the", "ledger"]
    out_json, out_grid = tmp_path / "words.json", tmp_path / "words.TextGrid"
    assert main(["transcribe", str(wav), "--out", str(out_json)]) == 0
    assert main(["transcribe", str(wav), "--out", str(out_grid)]) == 0
    assert read_transcript(out_json) == words
    assert read_transcript(out_grid) == words
    capsys.readouterr()
    assert main(["transcribe", str(wav), "--out", str(out_json)]) == 2
    assert "exists already" in capsys.readouterr().err
    assert main(["transcribe", str(wav), "--out", str(out_json), "--force"]) == 0


def test_cli_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "not_audio.wav").write_text("hello")
    assert main(["transcribe", str(tmp_path / "not_audio.wav"), "--out", str(tmp_path / "w.json")]) == 2
    assert main(["transcribe", str(tmp_path / "missing.wav"), "--out", str(tmp_path / "w.json")]) == 2
    assert main(["transcribe", str(tmp_path / "missing.wav"), "--out", str(tmp_path / "w.csv")]) == 2
    errors = capsys.readouterr().err.strip().splitlines()
    assert len(errors) == 3 and all(line.startswith("ohgesture transcribe: error: ") for line in errors)
    assert "not_audio.wav" in errors[0] and "missing.wav" in errors[1] and ".TextGrid" in errors[2]
    assert not (tmp_path / "w.json").exists()
