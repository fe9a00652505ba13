"""Training cost on this machine: steps per second, CPU seconds per step, peak memory and parameter
counts of the tiny and the paper-size configs, each with the batch its config sets.

The data have the papers' shapes: the real ZEGGS pair (75 joints x 6, 20 fps) and a synthetic corpus in
BEAT's layout (47 joints x 6, 15 fps), both preprocessed with the default features (acoustic 110-d +
Whisper tiny.en 384-d + MiniLM text 385-d). Each run is a fresh process, so its peak resident memory
(``resource.getrusage``) is its own. The first step is left out of the timing (allocation, warm-up); the
time of writing the checkpoint, which ``fit`` does when it stops, is measured apart and subtracted.

Run: .venv/bin/python benchmarks/bench_train.py
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch
from common import REPO_ROOT, data_dir, machine_line

from ohgesture.config import load_config
from ohgesture.data.preprocess import PreprocessSettings, preprocess
from ohgesture.data.synthetic import write_corpus
from ohgesture.train import Trainer
from ohgesture.training_config import TrainConfig

THREADS = 2
RUNS = (  # config, cache, timed steps
    ("ohgesture_tiny", "zeggs", 10),
    ("ohgesture_zeggs", "zeggs", 3),
    ("emog_tiny", "beat", 10),
    ("emog_beat", "beat", 2),
)


def zeggs_cache(out: Path) -> Path:
    """The real ZEGGS pair as a one-take folder corpus, at the thesis' 20 fps."""
    root = out / "zeggs"
    root.mkdir(parents=True)
    take = data_dir() / "zeggs" / "067_Speech_2_x_1_0"
    os.symlink(f"{take}_30fps.bvh", root / "067_Speech_2.bvh")
    os.symlink(f"{take}.wav", root / "067_Speech_2.wav")
    (root / "labels.csv").write_text("name,emotion,split\n067_Speech_2,neutral,train\n")
    preprocess("folder", root, out / "zeggs_cache", PreprocessSettings(fps=20.0))
    return out / "zeggs_cache"


def beat_cache(out: Path) -> Path:
    """Synthetic takes in BEAT's layout (47 upper-body joints after the loader's subset), at 15 fps."""
    write_corpus(out / "beat", takes=4, seconds=20, seed=0, layout="beat", fps=60)
    preprocess("beat", out / "beat", out / "beat_cache", PreprocessSettings(fps=15.0))
    return out / "beat_cache"


def measure(config_name: str, cache: str, steps: int, out: str) -> dict:
    """One run in this process: train 1 + ``steps`` steps and report cost and memory."""
    torch.set_num_threads(THREADS)
    path = REPO_ROOT / "configs" / f"{config_name}.yaml"
    settings = load_config(TrainConfig, path).train
    overrides = [f"train.steps={steps + 1}", "train.warmup_steps=1", "train.checkpoint_every=1000000"]
    config = load_config(TrainConfig, path, overrides)
    trainer = Trainer(config, cache, out)
    trainer.fit(stop_after=1)
    wall, cpu = time.perf_counter(), time.process_time()
    trainer.fit()
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    saving = time.perf_counter()
    trainer.save()
    saving = time.perf_counter() - saving
    return {
        "config": config_name,
        "parameters": sum(p.numel() for p in trainer.model.parameters()),
        "batch": settings.batch_size,
        "clip": f"{config.data.clip_frames} x {trainer.record['dims']['num_joints']} x "
                f"{trainer.record['dims']['channels']}",
        "audio": trainer.record["dims"]["audio_dim"],
        "seconds_per_step": (wall - saving) / steps,
        "cpu_seconds_per_step": cpu / steps,
        "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "gpu": f"batch {settings.batch_size}, lr {settings.lr:g}, bf16 {settings.bf16}, "
               f"{settings.steps} steps",
    }


def main() -> None:
    print(machine_line())
    print(f"torch {torch.__version__}, {THREADS} threads per run\n")
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        caches = {"zeggs": zeggs_cache(folder), "beat": beat_cache(folder)}
        rows = []
        for config, cache, steps in RUNS:
            command = [sys.executable, __file__, "--run", config, str(caches[cache]), str(steps),
                       str(folder / f"run_{config}")]
            result = subprocess.run(command, check=True, stdout=subprocess.PIPE, text=True)
            rows.append(json.loads(result.stdout.strip().splitlines()[-1]))
    print("| config | parameters | clip (N x J x C) | audio | batch | s / step | CPU s / step | steps / s "
          "| peak memory | on a GPU (the config's settings) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        print(f"| {row['config']} | {row['parameters']:,} | {row['clip']} | {row['audio']} | {row['batch']} "
              f"| {row['seconds_per_step']:.2f} | {row['cpu_seconds_per_step']:.2f} "
              f"| {1 / row['seconds_per_step']:.2f} | {row['peak_mb']:.0f} MB | {row['gpu']} |")


if __name__ == "__main__":
    if len(sys.argv) == 6 and sys.argv[1] == "--run":
        print(json.dumps(measure(sys.argv[2], sys.argv[3], int(sys.argv[4]), sys.argv[5])))
    else:
        main()
