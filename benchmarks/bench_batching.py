"""What batching clips and bf16 would buy: the paper-size denoisers' forward cost per clip against the
batch size, in float32 and under CPU bf16 autocast, with 2 torch threads.

`generate` denoises the clips of one file one after another (each seeds the next), one clip per
forward pass at guidance 1; `evaluate` batches the clips of 16 takes. This measures how much cheaper a
clip gets inside a batch, and what bf16 matmuls (AMX on recent Xeons) would add, to judge the levers
not taken (a parallel first pass over a file's clips; bf16 sampling). Random weights: speed only.

Run: .venv/bin/python benchmarks/bench_batching.py
"""

from __future__ import annotations

import os

import torch
from common import machine_line, median_seconds

from ohgesture.conditioning import Conditioning
from ohgesture.models.emog import EMoG, EMoGConfig
from ohgesture.models.ohgesture import OHGesture, OHGestureConfig

BATCHES = (1, 2, 4, 8, 16)
# (name, model, frames, joints, channels, audio dim, seeded): the paper configs' shapes
MODELS = [("OHGesture (ZEGGS)", lambda: OHGesture(OHGestureConfig(), 75, 6, 494, 0, 6, num_speakers=1),
           88, 75, 6, 494, True),
          ("EMoG (BEAT)", lambda: EMoG(EMoGConfig(), 47, 6, 494, 0, 8, num_speakers=30),
           34, 47, 6, 494, False)]


def inputs(batch: int, frames: int, joints: int, channels: int, audio: int, seeded: bool):
    cond = Conditioning(audio=torch.randn(batch, frames, audio), emotion=torch.zeros(batch, dtype=torch.long),
                        speaker=torch.zeros(batch, dtype=torch.long),
                        seed=torch.randn(batch, 8, joints, channels) if seeded else None)
    return torch.randn(batch, frames, joints, channels), torch.full((batch,), 500), cond


def per_clip_ms(model, batch: int, bf16: bool, shape) -> float:
    x, t, cond = inputs(batch, *shape)
    with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        return median_seconds(lambda: model(x, t, cond), repeats=5) * 1000 / batch


def main() -> None:
    torch.set_num_threads(2)
    print(f"# {machine_line()}, torch threads 2, load average {os.getloadavg()[0]:.1f} at start")
    print("| model | precision | " + " | ".join(f"batch {b} (ms / clip)" for b in BATCHES) + " |")
    print("|---|---|" + "---|" * len(BATCHES))
    for name, build, *shape in MODELS:
        model = build().eval()
        for bf16 in (False, True):
            cells = [f"{per_clip_ms(model, batch, bf16, shape):.1f}" for batch in BATCHES]
            precision = "bf16 autocast" if bf16 else "float32"
            print(f"| {name} | {precision} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
