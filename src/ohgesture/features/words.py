"""Words with times, and the alignment of a known word sequence to recognised words: the one place the
transcript readers (``text.py``) and the recogniser (``asr.py``) both build on, so neither imports the
other for its types.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

SAMPLE_RATE = 16000
"""The rate of the speech samples word times are measured against (that of ``features.audio``)."""


@dataclass(frozen=True, slots=True)
class Word:
    """One spoken word and the time span ``[start, end)`` it covers, in seconds."""

    text: str
    start: float
    end: float


def bare_word(token: str) -> str:
    """A word without the spaces and punctuation around it (" all." -> "all", "-synthesized" -> ...)."""
    return re.sub(r"^\W+|\W+$", "", token)


def align_words(texts: Sequence[str], heard: Sequence[Word], duration: float) -> list[Word]:
    """Times for ``texts`` from the recognised words ``heard`` (in time order), by sequence alignment.

    difflib matches the two word sequences (case and punctuation ignored). A matched word takes the
    recognised times; a run of words heard differently shares the span of what was heard instead; a run
    the recogniser missed shares the pause between its neighbours. Shares are proportional to word
    length. Recognised words absent from the text are dropped.
    """
    matcher = difflib.SequenceMatcher(
        None, [_key(text) for text in texts], [_key(word.text) for word in heard], autojunk=False
    )
    aligned: list[Word] = []
    for tag, i1, i2, j1, j2 in matcher.get_opcodes():
        if tag == "equal":
            aligned += [Word(texts[i1 + k], w.start, w.end) for k, w in enumerate(heard[j1:j2])]
        elif tag == "replace":
            aligned += _share(texts[i1:i2], heard[j1].start, heard[j2 - 1].end)
        elif tag == "delete":
            gap_start = heard[j1 - 1].end if j1 > 0 else 0.0
            gap_end = heard[j1].start if j1 < len(heard) else duration
            aligned += _share(texts[i1:i2], gap_start, max(gap_end, gap_start))
    return aligned


def _key(text: str) -> str:
    return bare_word(text).lower()


def _share(texts: Sequence[str], start: float, end: float) -> list[Word]:
    """Cut ``[start, end]`` into consecutive pieces, one per word, in proportion to the word lengths."""
    bounds = start + (end - start) * np.cumsum([0, *map(len, texts)]) / max(sum(map(len, texts)), 1)
    return [Word(text, float(a), float(b)) for text, a, b in zip(texts, bounds[:-1], bounds[1:], strict=True)]
