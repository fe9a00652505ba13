"""Generation speed of the paper-size OHGesture (ZEGGS) and EMoG (BEAT) models on this CPU.

Random weights are fine for speed: each model is trained for one step on a cache of real dimensions
(the ZEGGS pair: 75 joints, acoustic + Whisper features; a synthetic corpus in BEAT's layout: 47
joints), then generates for 60 s of new speech (the ZEGGS take's first minute), features included,
reporting wall and CPU seconds (CPU time is less disturbed by other jobs on a shared machine):

- ``ohgesture generate`` as a user runs it, in a fresh process (start-up, model loading, speech
  features, sampling, BVH writing): wall seconds and real-time factor;
- in process, after start-up (the pipeline built and its first call done on other audio, so that
  one-time library start-up is left out; the speech features of the minute are not cached).

Each row is one sampler setting (``--settings``; "default" is what ``generate`` does without
options). ``--ddpm`` adds DDPM 1000 (one clip's length of speech, scaled by the number of clips in
60 s); ``--memory`` the peak memory of 10 minutes of speech. ``--workdir`` keeps the checkpoints
between runs. Run it against another source tree with ``PYTHONPATH=OTHER/src`` for a before/after.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import soundfile as sf
import torch
from common import data_dir, machine_line

from ohgesture.config import load_config
from ohgesture.data.preprocess import PreprocessSettings, preprocess
from ohgesture.data.synthetic import write_corpus
from ohgesture.features.audio import load_audio
from ohgesture.pipeline import SCHEDULES, GesturePipeline, clip_starts
from ohgesture.train import Trainer
from ohgesture.training_config import TrainConfig

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
SPEECH_SECONDS = 60.0
SAMPLE_RATE = 16000
MODELS = {"ohgesture": ("OHGesture (ZEGGS, 88-frame clips)", "ohgesture_zeggs.yaml"),
          "emog": ("EMoG (BEAT, 34-frame clips)", "emog_beat.yaml")}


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


def paper_checkpoint(model: str, folder: Path) -> Path:
    """A checkpoint of the paper-size config after one training step (kept in ``folder``)."""
    out = folder / model
    if not (out / "checkpoint" / "config.json").exists():
        cache = folder / ("zeggs_cache" if model == "ohgesture" else "beat_cache")
        if not cache.exists():
            cache = zeggs_cache(folder) if model == "ohgesture" else beat_cache(folder)
        overrides = ["train.steps=1", "train.batch_size=2", "data.text=false", "data.stride=20"]
        Trainer(load_config(TrainConfig, CONFIGS / MODELS[model][1], overrides), cache, out).fit()
    return out / "checkpoint"


def parse_setting(text: str) -> dict[str, object]:
    """"default", or "SAMPLER:STEPS[:GUIDANCE]" such as "ddim:25:2", each optionally followed by
    "/SCHEDULE" and "/PRECISION" ("default/sequential", "dpmpp:10/parallel/bfloat16")."""
    base, *extra = text.split("/")
    chosen: dict[str, object] = {}
    for part in extra:
        chosen["schedule" if part in SCHEDULES else "precision"] = part
    if base == "default":
        return chosen
    sampler, steps, *guidance = base.split(":")
    return {"sampler": sampler, "steps": int(steps), **({"guidance": float(guidance[0])} if guidance else {}),
            **chosen}


def cli_options(setting: dict[str, object]) -> list[str]:
    return [item for key, value in setting.items() for item in (f"--{key}", str(value))]


def children_cpu_seconds() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def cli_seconds(checkpoint: Path, wav: Path, setting: dict[str, object], folder: Path) -> tuple[float, float]:
    """(wall, CPU) seconds of ``ohgesture generate`` in a fresh process."""
    out = folder / "out.bvh"
    command = [sys.executable, "-m", "ohgesture", "generate", "--checkpoint", str(checkpoint), "--audio",
               str(wav), "--emotion", "neutral", "--out", str(out), "--force", *cli_options(setting)]
    start, cpu = time.perf_counter(), children_cpu_seconds()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start, children_cpu_seconds() - cpu


def in_process_seconds(pipe: GesturePipeline, audio: np.ndarray, **setting) -> tuple[float, float]:
    """(wall, CPU) seconds of one pipeline call."""
    start, cpu = time.perf_counter(), time.process_time()
    pipe(audio, emotion="neutral", **setting)
    return time.perf_counter() - start, time.process_time() - cpu


def row(name: str, label: str, seconds: tuple[float, float], scale: int = 1) -> str:
    wall, cpu = seconds[0] * scale, seconds[1] * scale
    return f"| {name} | {label} | {wall:.1f} | {cpu:.1f} | {wall / SPEECH_SECONDS:.3f} |"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", choices=sorted(MODELS), default=["ohgesture", "emog"])
    parser.add_argument("--settings", nargs="+", default=["default"],
                        help='"default" or SAMPLER:STEPS[:G], then optionally /parallel or /sequential '
                             'and /float32 or /bfloat16')
    parser.add_argument("--workdir", type=Path, help="keep the checkpoints here between runs")
    parser.add_argument("--ddpm", action="store_true", help="also DDPM 1000 (one clip, scaled)")
    parser.add_argument("--memory", action="store_true", help="also the peak memory of 10 min of speech")
    args = parser.parse_args()
    torch.set_num_threads(os.cpu_count() or 1)
    speech = load_audio(data_dir() / "zeggs" / "067_Speech_2_x_1_0.wav")
    minute = speech[: int(SPEECH_SECONDS * SAMPLE_RATE)]
    other = load_audio(data_dir() / "beat" / "2_scott_0_1_1.wav")[: 10 * SAMPLE_RATE]
    load = os.getloadavg()[0]
    print(f"# {machine_line()}, torch threads {torch.get_num_threads()}, load average {load:.1f} at start")
    print(f"{SPEECH_SECONDS:g} s of new speech (ZEGGS take), features included, emotion neutral")
    print("| model | setting | wall seconds | CPU seconds | real-time factor (wall) |")
    print("|---|---|---|---|---|", flush=True)
    with tempfile.TemporaryDirectory() as scratch:
        folder = args.workdir or Path(scratch)
        folder.mkdir(parents=True, exist_ok=True)
        wav = Path(scratch) / "minute.wav"
        sf.write(wav, minute, SAMPLE_RATE)
        for model in args.models:
            name, checkpoint = MODELS[model][0], paper_checkpoint(model, folder)
            for text in args.settings:
                seconds = cli_seconds(checkpoint, wav, parse_setting(text), Path(scratch))
                print(row(name, f"`generate` {text}", seconds), flush=True)
            pipe = GesturePipeline.from_pretrained(checkpoint)
            pipe(other, emotion="neutral", steps=2)  # start-up: libraries, encoder, first forward
            for text in args.settings:
                seconds = in_process_seconds(pipe, minute, **parse_setting(text))
                print(row(name, f"{text}, in process", seconds), flush=True)
            if args.ddpm:
                one_clip = speech[: int(pipe.clip_frames / pipe.fps * SAMPLE_RATE)]
                clips = len(clip_starts(round(SPEECH_SECONDS * pipe.fps), pipe.clip_frames, pipe.overlap))
                ddpm = in_process_seconds(pipe, one_clip, sampler="ddpm", steps=1000)
                print(row(name, f"DDPM 1000 (one clip x {clips}), in process", ddpm, clips), flush=True)
        if args.memory:
            pipe = GesturePipeline.from_pretrained(paper_checkpoint("ohgesture", folder))
            pipe(minute, emotion="neutral", steps=2)
            before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            ten_minutes = np.tile(speech, int(np.ceil(600 * SAMPLE_RATE / len(speech))))[: 600 * SAMPLE_RATE]
            seconds = in_process_seconds(pipe, ten_minutes, steps=2)[0]
            after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            print(f"10 min of speech, OHGesture 2 steps: {seconds:.0f} s; peak memory {before:.0f} MB after "
                  f"1 min, {after:.0f} MB after 10 min")


if __name__ == "__main__":
    main()
