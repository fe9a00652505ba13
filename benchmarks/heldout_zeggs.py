"""The held-out experiment on the real ZEGGS pair: train on the first 80 % of the take (cut into 5 s
takes), generate for the last 20 % of its speech, and judge timing and smoothness against the true
motion of that speech (docs/quality.md).

Printed per run: mean acceleration and jerk of the generated and the true motion at 20 fps and their
ratios; the speed-onset correlation of each with its own speech and with other speech (the BEAT takes'
first seconds); mean joint speed. Each figure is the mean over ``--samples`` generation seeds.

Run: .venv/bin/python benchmarks/heldout_zeggs.py --work /tmp/heldout [--steps 1000] [KEY=VALUE ...]
     (``--smooth HZ`` also scores the same samples after the rotation low-pass; ``--reuse`` skips
     preprocessing and training when the run folder exists; ``--figure F.png`` plots the speed and
     onset curves)
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import soundfile
from common import REPO_ROOT, data_dir, machine_line

from ohgesture import read_bvh
from ohgesture.cli import main
from ohgesture.evaluate import evaluate, markdown, write_report
from ohgesture.features.audio import load_audio
from ohgesture.metrics import (
    mean_acceleration,
    mean_jerk,
    mean_speed,
    plot_speed_and_onsets,
    speed_onset_correlation,
)
from ohgesture.motion import Motion, resample, write_bvh
from ohgesture.motion.smoothing import smooth_rotations
from ohgesture.pipeline import GesturePipeline

SR = 16000
FPS = 20.0
TAKE_SECONDS = 5.0
TRAIN_FRACTION = 0.8
WRISTS = (12, 38)  # RightHand, LeftHand of the ZEGGS skeleton
OTHER_SPEECH = ("2_scott_0_1_1.wav", "2_scott_0_2_2.wav", "2_scott_0_3_3.wav")


def cut_corpus(out: Path) -> tuple[Motion, np.ndarray]:
    """The ZEGGS take as a folder corpus in ``out``: 5 s takes, those of the first 80 % in the train
    split, those of the last 20 % in the test split (for ``ohgesture evaluate``; training never reads
    them). Returns the held-out part whole: its true motion (30 fps) and its speech (16 kHz)."""
    zeggs = data_dir() / "zeggs"
    motion = read_bvh(zeggs / "067_Speech_2_x_1_0_30fps.bvh")
    audio = load_audio(zeggs / "067_Speech_2_x_1_0.wav")
    cut = TRAIN_FRACTION * motion.duration
    out.mkdir(parents=True, exist_ok=True)
    rows = ["name,split"]
    for split, first, last in (("train", 0.0, cut), ("test", cut, motion.duration)):
        for index, start in enumerate(np.arange(first, last - TAKE_SECONDS / 2, TAKE_SECONDS)):
            stop = last if last - start < 1.5 * TAKE_SECONDS else start + TAKE_SECONDS
            name = f"{split}{index:02d}"
            write_bvh(motion.slice(round(start * motion.fps), round(stop * motion.fps)), out / f"{name}.bvh")
            soundfile.write(out / f"{name}.wav", audio[round(start * SR):round(stop * SR)], SR)
            rows.append(f"{name},{split}")
    (out / "labels.csv").write_text("\n".join(rows) + "\n")
    held = motion.slice(round(cut * motion.fps), motion.num_frames)
    return held, audio[round(cut * SR):round(cut * SR) + round(held.duration * SR)]


def other_speech(seconds: float) -> list[np.ndarray]:
    """Speech of another speaker (BEAT), as long as the held-out speech."""
    return [load_audio(data_dir() / "beat" / name)[: round(seconds * SR)] for name in OTHER_SPEECH]


def judge(positions: np.ndarray, audio: np.ndarray, others: list[np.ndarray]) -> dict[str, float]:
    """Smoothness and synchrony of one motion's joint positions (T, J, 3) at 20 fps."""
    return {
        "acceleration": mean_acceleration(positions, FPS),
        "wrists": mean_acceleration(positions, FPS, WRISTS),
        "jerk": mean_jerk(positions, FPS),
        "speed": float(mean_speed(positions, FPS).mean()),
        "own": speed_onset_correlation(positions, FPS, audio, SR),
        "other": float(np.mean([speed_onset_correlation(positions, FPS, o, SR) for o in others])),
    }


def summary(generated: list[dict[str, float]], truth: dict[str, float]) -> dict[str, float]:
    mean = {key: float(np.mean([g[key] for g in generated])) for key in generated[0]}
    return {
        **mean,
        "acceleration_ratio": mean["acceleration"] / truth["acceleration"],
        "jerk_ratio": mean["jerk"] / truth["jerk"],
        "wrist_ratio": mean["wrists"] / truth["wrists"],
        "own_vs_truth": mean["own"] / truth["own"],
        "own_minus_other": mean["own"] - mean["other"],
    }


def train(work: Path, config: str, minutes: float, steps: int, overrides: list[str], reuse: bool) -> Path:
    corpus, cache, run = work / "corpus", work / "cache", work / "run"
    if not cache.exists():
        cut_corpus(corpus)
        args = ["preprocess", "--dataset", "folder", "--root", str(corpus), "--out", str(cache),
                "--fps", str(FPS), "--speech-encoder", "none", "--no-text"]
        if main(args) != 0:
            raise SystemExit("preprocessing failed")
    if not (reuse and (run / "checkpoint").exists()):
        args = ["train", "--config", str(REPO_ROOT / "configs" / f"{config}.yaml"), "--data", str(cache),
                "--out", str(run), "--max-steps", str(steps), "--max-minutes", str(minutes), "--force",
                *overrides]
        if main(args) != 0:
            raise SystemExit("training failed")
    return run / "checkpoint"


def main_script() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--work", type=Path, required=True)
    parser.add_argument("--config", default="ohgesture_tiny")
    parser.add_argument("--minutes", type=float, default=30.0)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--samples", type=int, default=3)
    parser.add_argument("--ddim", type=int, default=25)
    parser.add_argument("--smooth", type=float, action="append", default=[], help="cut-off (Hz) to try")
    parser.add_argument("--reuse", action="store_true")
    parser.add_argument("--evaluate", action="store_true", help="also `ohgesture evaluate` the test take")
    parser.add_argument("--figure", type=Path, help="PNG of speed and onset curves, true vs generated")
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args()
    print(f"# heldout_zeggs: {machine_line()}, config {args.config} {' '.join(args.overrides)}")
    started = time.perf_counter()
    checkpoint = train(args.work, args.config, args.minutes, args.steps, args.overrides, args.reuse)
    held, audio = cut_corpus(args.work / "held")
    others = other_speech(held.duration)
    true_motion = resample(held, FPS)
    truth = judge(true_motion.global_positions(), audio, others)
    pipe = GesturePipeline.from_pretrained(checkpoint)
    motions = [pipe(audio, steps=args.ddim, seed=seed) for seed in range(args.samples)]
    results = {"truth": truth, "model": summary([judge(m.global_positions(), audio, others) for m in motions],
                                                truth)}
    for cutoff in args.smooth:
        smoothed = [smooth_rotations(m, cutoff) for m in motions]
        results[f"smooth {cutoff:g} Hz"] = summary(
            [judge(m.global_positions(), audio, others) for m in smoothed], truth)
    if args.figure is not None:
        curves = {"true motion": true_motion.global_positions(),
                  "generated (seed 0)": motions[0].global_positions()}
        for cutoff in args.smooth[:1]:
            smoothed = smooth_rotations(motions[0], cutoff)
            curves[f"generated, --smooth {cutoff:g}"] = smoothed.global_positions()
        plot_speed_and_onsets(curves, FPS, audio, SR, args.figure)
    if args.evaluate:
        report = evaluate(checkpoint, args.work / "cache", "test", steps=args.ddim)
        write_report(report, args.work / "report.json")
        print(markdown(report))
    state = json.loads((checkpoint.parent / "losses.json").read_text()) if (
        checkpoint.parent / "losses.json").exists() else []
    print(f"trained steps: {len(state)}; total {time.perf_counter() - started:.0f} s")
    keys = ("acceleration", "acceleration_ratio", "jerk_ratio", "wrist_ratio", "speed", "own", "other",
            "own_vs_truth", "own_minus_other")
    print("| system | " + " | ".join(keys) + " |")
    print("|---" * (len(keys) + 1) + "|")
    for name, values in results.items():
        print(f"| {name} | " + " | ".join(f"{values[k]:.3g}" if k in values else "" for k in keys) + " |")


if __name__ == "__main__":
    main_script()
