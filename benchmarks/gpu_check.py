"""GPU check: both paper configs trained in bf16 on a synthetic corpus in BEAT's layout, their cost,
DDIM 25 generation speed, and a one-GPU torchrun run over NCCL.

For each of ``ohgesture_zeggs`` and ``emog_beat`` (their batch, widths and lr, ``train.bf16`` on): 200
training steps (``--steps``) on synthetic takes in BEAT's layout (47 upper-body joints x 6, 15 fps),
preprocessed with the default features (acoustic + Whisper tiny.en + MiniLM text); the loss must stay
finite and fall (mean of the last tenth of the steps below the first tenth's). Reported: steps per
second (first step left out), peak GPU memory (``torch.cuda.max_memory_allocated``; resident memory on
CPU), then the trained checkpoint generates 60 s of unseen speech with DDIM 25 (real-time factor).
Last, ``torchrun --nproc_per_node=1`` starts one worker that joins an NCCL group (gloo on CPU), checks an
all-reduce and trains a few steps. The exit status is 1 when a check fails.

Run on a GPU:  python benchmarks/gpu_check.py
Smoke run of the same logic on a CPU (tiny configs, acoustic features only, no bf16):
    python benchmarks/gpu_check.py --device cpu --steps 2 --tiny
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from common import REPO_ROOT, machine_line

from ohgesture.config import load_config
from ohgesture.data.preprocess import PreprocessSettings, preprocess
from ohgesture.data.synthetic import synthesize_take, write_corpus
from ohgesture.pipeline import GesturePipeline
from ohgesture.train import Process, Trainer
from ohgesture.training_config import TrainConfig

PAPER = ("ohgesture_zeggs", "emog_beat")
TINY = ("ohgesture_tiny", "emog_tiny")
SPEECH_SECONDS = 60.0


def corpus(out: Path, tiny: bool) -> Path:
    """Synthetic takes in BEAT's layout at 15 fps; the default features, or acoustic only (``tiny``)."""
    write_corpus(out / "beat", takes=4 if tiny else 16, seconds=20, seed=0, layout="beat", fps=60)
    settings = PreprocessSettings(fps=15.0)
    if tiny:
        settings = PreprocessSettings(fps=15.0, speech_encoder=None, text=False)
    preprocess("beat", out / "beat", out / "cache", settings)
    return out / "cache"


def overrides(steps: int, tiny: bool) -> list[str]:
    chosen = [f"train.steps={steps}", "train.warmup_steps=10", "train.checkpoint_every=1000000",
              "train.bf16=true"]
    small = ["train.batch_size=4", "data.audio_features=[acoustic]", "data.text=false"]
    return chosen + (small if tiny else [])


def loss_verdict(history: list[float]) -> tuple[bool, bool | None]:
    """(finite, falling): falling when the mean of the last tenth of the steps is below the first
    tenth's; None when there are too few steps (< 20) to judge."""
    finite = bool(np.isfinite(history).all())
    if len(history) < 20:
        return finite, None
    tenth = len(history) // 10
    return finite, bool(np.mean(history[-tenth:]) < np.mean(history[:tenth]))


def peak_memory_mb(device: torch.device) -> float:
    if device.type == "cuda":
        return torch.cuda.max_memory_allocated(device) / 2**20
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def train_and_generate(name: str, cache: Path, out: Path, device: torch.device, steps: int,
                       tiny: bool) -> dict:
    """One config: train, time, then generate 60 s of speech with DDIM 25 from its checkpoint."""
    config = load_config(TrainConfig, REPO_ROOT / "configs" / f"{name}.yaml", overrides(steps, tiny))
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
    trainer = Trainer(config, cache, out / name, process=Process(0, 1, device))
    trainer.fit(stop_after=1)
    started = time.perf_counter()
    history = trainer.fit()
    seconds = time.perf_counter() - started
    finite, falling = loss_verdict(history)
    pipe = GesturePipeline.from_pretrained(trainer.checkpoint_dir, device=device)
    speech = synthesize_take(100, seconds=SPEECH_SECONDS, seed=1).audio
    pipe(speech[: 16000 * 5], steps=2)  # warm-up
    started = time.perf_counter()
    motion = pipe(speech, emotion="happiness", steps=2 if tiny else 25, sampler="ddim", guidance=2.0)
    generation = time.perf_counter() - started
    return {
        "config": name,
        "parameters": sum(p.numel() for p in trainer.model.parameters()),
        "batch": config.train.batch_size,
        "bf16": device.type == "cuda" and config.train.bf16,
        "loss_first": history[0],
        "loss_last": history[-1],
        "finite": finite,
        "falling": falling,
        "steps_per_second": (len(history) - 1) / seconds if len(history) > 1 else math.nan,
        "peak_memory_mb": peak_memory_mb(device),
        "generated_frames": motion.num_frames,
        "real_time_factor": generation / SPEECH_SECONDS,
    }


def torchrun_check(cache: Path, out: Path, device: torch.device, tiny: bool) -> dict:
    """``torchrun --nproc_per_node=1`` running :func:`worker`: NCCL (gloo on CPU) and a short training."""
    torchrun = Path(sys.executable).with_name("torchrun")
    command = [str(torchrun), "--nproc_per_node=1", "--master_port=29561", __file__, "--worker",
               str(cache), str(out / "torchrun"), device.type, "1" if tiny else "0"]
    started = time.perf_counter()
    result = subprocess.run(command, capture_output=True, text=True, timeout=1800,
                            env={**os.environ, "OMP_NUM_THREADS": "1"})
    report = {"ok": result.returncode == 0, "seconds": time.perf_counter() - started}
    lines = [line for line in result.stdout.splitlines() if line.startswith("{")]
    if lines:
        report.update(json.loads(lines[-1]))
    if result.returncode:
        report["error"] = (result.stderr.strip().splitlines() or ["(no output)"])[-1]
    return report


def worker(cache: str, out: str, device_type: str, tiny: bool) -> None:
    """Inside torchrun: join the group, check an all-reduce over the backend, train 5 steps."""
    import torch.distributed as dist

    backend = "nccl" if device_type == "cuda" else "gloo"
    dist.init_process_group(backend)
    device = torch.device(f"cuda:{int(os.environ['LOCAL_RANK'])}" if device_type == "cuda" else "cpu")
    value = torch.ones(1, device=device)
    dist.all_reduce(value)
    name = TINY[1] if tiny else PAPER[1]
    config = load_config(TrainConfig, REPO_ROOT / "configs" / f"{name}.yaml", overrides(5, tiny))
    history = Trainer(config, cache, out, process=Process(dist.get_rank(), 1, device)).fit()
    dist.barrier()
    dist.destroy_process_group()
    print(json.dumps({"backend": backend, "world": int(os.environ["WORLD_SIZE"]),
                      "all_reduce": value.item(), "losses_finite": bool(np.isfinite(history).all())}))


def markdown(rows: list[dict], run: dict) -> str:
    lines = ["| config | parameters | batch | bf16 | loss first -> last | finite | falling | steps / s "
             "| peak memory | DDIM 25, 60 s of speech |", "|---|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        lines.append(f"| {row['config']} | {row['parameters']:,} | {row['batch']} | {row['bf16']} "
                     f"| {row['loss_first']:.3f} -> {row['loss_last']:.3f} | {row['finite']} "
                     f"| {row['falling']} "
                     f"| {row['steps_per_second']:.2f} | {row['peak_memory_mb']:.0f} MB "
                     f"| real-time factor {row['real_time_factor']:.3f} |")
    lines.append(f"\ntorchrun, 1 process: {json.dumps(run)}")
    return "\n".join(lines)


def passed(rows: list[dict], run: dict) -> bool:
    return run["ok"] and run.get("losses_finite", False) and all(
        row["finite"] and row["falling"] is not False for row in rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cuda", help="cuda (default) or cpu")
    parser.add_argument("--steps", type=int, default=200, help="training steps per config")
    parser.add_argument("--tiny", action="store_true", help="the tiny configs and acoustic features only")
    parser.add_argument("--json", type=Path, help="also write the results as JSON")
    args = parser.parse_args(argv)
    device = torch.device(args.device)
    if device.type == "cuda" and not torch.cuda.is_available():
        print("no CUDA device here: run on a GPU machine, or --device cpu for a smoke run", file=sys.stderr)
        return 2
    print(machine_line(), platform.processor() or "", sep="; ")
    name = torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu"
    print(f"torch {torch.__version__}, device {name}")
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        cache = corpus(folder, args.tiny)
        rows = [train_and_generate(name, cache, folder, device, args.steps, args.tiny)
                for name in (TINY if args.tiny else PAPER)]
        run = torchrun_check(cache, folder, device, args.tiny)
    print(markdown(rows, run))
    if args.json is not None:
        args.json.write_text(json.dumps({"rows": rows, "torchrun": run}, indent=2))
    return 0 if passed(rows, run) else 1


if __name__ == "__main__":
    if len(sys.argv) == 6 and sys.argv[1] == "--worker":
        worker(sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5] == "1")
    else:
        sys.exit(main())
