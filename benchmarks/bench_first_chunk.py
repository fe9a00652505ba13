"""Time to the first streamed chunk: ``GesturePipeline.stream`` on 10 s, 60 s and 10 min of speech.

The paper-size OHGesture (random weights, trained one step on the ZEGGS pair: acoustic + Whisper
features), DDIM 10, guidance 2. The features are computed clip by clip as the clips need them, so the
first chunk should not wait for the whole file's features (target: within 1 s for any length). The
audio is in memory (a file's decoding comes before and is not counted).
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from bench_generate import paper_checkpoint
from common import data_dir, machine_line

from ohgesture.features.audio import load_audio
from ohgesture.pipeline import GesturePipeline


def first_and_total(pipe, audio: np.ndarray) -> tuple[float, float]:
    start = time.perf_counter()
    stream = pipe.stream(audio, emotion="neutral", steps=10, guidance=2.0)
    next(stream)
    first = time.perf_counter() - start
    for _ in stream:
        pass
    return first, time.perf_counter() - start


def main() -> None:
    torch.set_num_threads(os.cpu_count() or 1)
    speech = load_audio(data_dir() / "zeggs" / "067_Speech_2_x_1_0.wav")
    print(f"# {machine_line()}, torch threads {torch.get_num_threads()}, load {os.getloadavg()[0]:.1f}")
    print("| audio | first chunk (s) | all (s) |")
    print("|---|---|---|", flush=True)
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(os.environ.get("BENCH_WORKDIR", scratch))  # keep the checkpoint between runs
        pipe = GesturePipeline.from_pretrained(paper_checkpoint("ohgesture", folder))
        first_and_total(pipe, speech[: 10 * 16000])  # start-up (librosa, Whisper) is not streaming
        for seconds in (10, 60, 600):
            audio = np.tile(speech, int(np.ceil(seconds * 16000 / len(speech))))[: seconds * 16000]
            if seconds < 600:
                first, total = first_and_total(pipe, audio)
                print(f"| {seconds} s | {first:.2f} | {total:.1f} |", flush=True)
            else:  # the whole of 10 minutes is bench_generate's
                print(f"| {seconds} s | {first_only(pipe, audio):.2f} | |", flush=True)


def first_only(pipe, audio: np.ndarray) -> float:
    start = time.perf_counter()
    next(pipe.stream(audio, emotion="neutral", steps=10, guidance=2.0))
    return time.perf_counter() - start


if __name__ == "__main__":
    main()
