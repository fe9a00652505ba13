"""Generation speed of the paper-size OHGesture (ZEGGS) and EMoG (BEAT) models on this CPU.

Random weights are fine for speed: each model is trained for one step on a cache of real dimensions
(the ZEGGS pair: 75 joints, acoustic + Whisper features; a synthetic corpus in BEAT's layout: 47
joints), then generates for 60 s of speech, features included, with DDIM 10 / 25 / 50 steps and DDPM
1000 (measured on one clip's length of speech and scaled by the number of clips in 60 s). Also the peak
memory of 10 minutes of speech (DDIM 2 steps: memory, not speed).
"""

from __future__ import annotations

import os
import resource
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from common import data_dir, machine_line

from ohgesture.config import load_config
from ohgesture.data.preprocess import PreprocessSettings, preprocess
from ohgesture.data.synthetic import write_corpus
from ohgesture.features.audio import load_audio
from ohgesture.pipeline import GesturePipeline, clip_starts
from ohgesture.train import Trainer
from ohgesture.training_config import TrainConfig

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
SPEECH_SECONDS = 60.0


def zeggs_cache(folder: Path) -> Path:
    root = folder / "zeggs"
    root.mkdir()
    shared = data_dir() / "zeggs"
    os.symlink(shared / "067_Speech_2_x_1_0_30fps.bvh", root / "take.bvh")
    os.symlink(shared / "067_Speech_2_x_1_0.wav", root / "take.wav")
    (root / "labels.csv").write_text("name,emotion,split\ntake,neutral,train\n")
    preprocess("folder", root, folder / "zeggs_cache", PreprocessSettings(fps=20.0, text=False))
    return folder / "zeggs_cache"


def beat_cache(folder: Path) -> Path:
    write_corpus(folder / "beat", takes=4, seconds=12, seed=0, layout="beat", fps=30)
    preprocess("beat", folder / "beat", folder / "beat_cache", PreprocessSettings(fps=15.0, text=False))
    return folder / "beat_cache"


def paper_checkpoint(config_name: str, cache: Path, out: Path) -> GesturePipeline:
    overrides = ["train.steps=1", "train.batch_size=2", "data.text=false", "data.stride=20"]
    Trainer(load_config(TrainConfig, CONFIGS / config_name, overrides), cache, out).fit()
    return GesturePipeline.from_pretrained(out / "checkpoint")


def timed(pipe: GesturePipeline, audio: np.ndarray, **controls) -> float:
    start = time.perf_counter()
    pipe(audio, emotion="neutral", **controls)
    return time.perf_counter() - start


def main() -> None:
    torch.set_num_threads(os.cpu_count() or 1)
    speech = load_audio(data_dir() / "zeggs" / "067_Speech_2_x_1_0.wav")
    minute = speech[: int(SPEECH_SECONDS * 16000)]
    print(f"# {machine_line()}, torch threads {torch.get_num_threads()}")
    print(f"{SPEECH_SECONDS:g} s of speech (ZEGGS take), features included")
    print("| model | sampler | seconds | real-time factor |")
    print("|---|---|---|---|", flush=True)
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        pipes = {"OHGesture (ZEGGS, 88-frame clips, guidance 2)": paper_checkpoint(
                     "ohgesture_zeggs.yaml", zeggs_cache(folder), folder / "ohgesture"),
                 "EMoG (BEAT, 34-frame clips, guidance 2)": paper_checkpoint(
                     "emog_beat.yaml", beat_cache(folder), folder / "emog")}
        for name, pipe in pipes.items():
            pipe.audio_features(minute)  # first-call start-up (librosa, Whisper) is not generation
            ddim = {}
            for n in (10, 25, 50):
                ddim[n] = timed(pipe, minute, steps=n, guidance=2.0)
                print(f"| {name} | DDIM {n} | {ddim[n]:.1f} | {ddim[n] / SPEECH_SECONDS:.2f} |", flush=True)
            one_clip = speech[: int(pipe.clip_frames / pipe.fps * 16000)]
            clips = len(clip_starts(round(SPEECH_SECONDS * pipe.fps), pipe.clip_frames, pipe.overlap))
            ddpm = timed(pipe, one_clip, sampler="ddpm", steps=1000, guidance=2.0) * clips
            print(f"| {name} | DDPM 1000 (one clip x {clips}) | {ddpm:.1f} | {ddpm / SPEECH_SECONDS:.2f} |")
            print(f"| {name} | DDPM 1000 / DDIM 25 | {ddpm / ddim[25]:.1f}x | |", flush=True)
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        ten_minutes = np.tile(speech, int(np.ceil(600 * 16000 / len(speech))))[: 600 * 16000]
        pipe = next(iter(pipes.values()))
        ten_seconds = timed(pipe, ten_minutes, steps=2, guidance=2.0)
        after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"10 min of speech, OHGesture DDIM 2: {ten_seconds:.0f} s; peak memory {before:.0f} MB before, "
          f"{after:.0f} MB after")


if __name__ == "__main__":
    main()
