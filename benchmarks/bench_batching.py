"""What batching clips and bf16 buy: the paper-size denoisers' forward cost per clip against the batch
size, in float32, under CPU bf16 autocast, and (for a model that names a ``bfloat16_trunk``: EMoG) with
its trunk's weights held in bf16 (``models.precision.bfloat16_copy``, what ``--precision auto`` runs).

Each cell is the median wall time per clip of one forward pass over the batch, then the CPU time per
clip in brackets (less disturbed by other jobs on a shared machine). The last column is how far the
bf16 output of a batch of 16 lies from the float32 one: ``|out_bf16 - out_f32| / |out_f32|`` over the
batch. Random weights (AdaLN's zero-initialised projections drawn as well, so that every layer takes
part): speed and rounding only, not skill.

Run: .venv/bin/python benchmarks/bench_batching.py [--threads 2] [--batches 1 4 16]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import torch
from common import machine_line

from ohgesture.conditioning import Conditioning
from ohgesture.models.emog import EMoG, EMoGConfig
from ohgesture.models.ohgesture import OHGesture, OHGestureConfig
from ohgesture.models.precision import bfloat16_copy

# (name, model, frames, joints, channels, audio dim, seeded): the paper configs' shapes
MODELS = [("OHGesture (ZEGGS)", lambda: OHGesture(OHGestureConfig(), 75, 6, 494, 0, 6, num_speakers=1),
           88, 75, 6, 494, True),
          ("EMoG (BEAT)", lambda: EMoG(EMoGConfig(), 47, 6, 494, 0, 8, num_speakers=30),
           34, 47, 6, 494, False)]


def random_weights(model: torch.nn.Module) -> torch.nn.Module:
    """The model with its all-zero weight matrices (adaLN-Zero's) drawn small, so that they count."""
    with torch.no_grad():
        for parameter in model.parameters():
            if parameter.ndim == 2 and not parameter.any():
                parameter.normal_(0.0, 0.02)
    return model.eval()


def inputs(batch: int, frames: int, joints: int, channels: int, audio: int, seeded: bool):
    generator = torch.Generator().manual_seed(batch)
    labels = torch.zeros(batch, dtype=torch.long)
    cond = Conditioning(audio=torch.randn(batch, frames, audio, generator=generator),
                        emotion=labels, speaker=labels,
                        seed=torch.randn(batch, 8, joints, channels, generator=generator) if seeded else None)
    return torch.randn(batch, frames, joints, channels, generator=generator), torch.full((batch,), 500), cond


def forward(network, autocast: bool, x, t, cond) -> torch.Tensor:
    with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=autocast):
        return network(x, t, cond)


def per_clip_ms(network, autocast: bool, batch: int, shape, repeats: int = 5) -> tuple[float, float]:
    """Median (wall, CPU) milliseconds per clip of a forward over ``batch`` clips, after a warm-up."""
    x, t, cond = inputs(batch, *shape)
    forward(network, autocast, x, t, cond)
    times = []
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        forward(network, autocast, x, t, cond)
        times.append((time.perf_counter() - wall, time.process_time() - cpu))
    return tuple(statistics.median(column) * 1000 / batch for column in zip(*times, strict=True))


def relative_error(network, autocast: bool, reference, shape) -> float:
    """``|out - out_f32| / |out_f32|`` of a batch of 16."""
    x, t, cond = inputs(16, *shape)
    exact = forward(reference, False, x, t, cond)
    return ((forward(network, autocast, x, t, cond) - exact).norm() / exact.norm()).item()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 2, 4, 8, 16])
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    amx = bool(getattr(torch.cpu, "_is_amx_tile_supported", lambda: False)())
    print(f"# {machine_line()}, torch threads {args.threads}, AMX {amx}, "
          f"load average {os.getloadavg()[0]:.1f} at start")
    print("| model | precision | " + " | ".join(f"batch {b} ms / clip (CPU)" for b in args.batches)
          + " | error vs float32 (batch 16) |")
    print("|---|---|" + "---|" * (len(args.batches) + 1))
    for name, build, *shape in MODELS:
        torch.manual_seed(0)
        model = random_weights(build())
        ways = [("float32", model, False), ("bf16 autocast", model, True)]
        if model.bfloat16_trunk:
            ways.append(("bf16 weights (trunk)", bfloat16_copy(model), False))
        for precision, network, autocast in ways:
            cells = [per_clip_ms(network, autocast, batch, shape) for batch in args.batches]
            error = relative_error(network, autocast, model, shape)
            print(f"| {name} | {precision} | " + " | ".join(f"{wall:.1f} ({cpu:.1f})" for wall, cpu in cells)
                  + f" | {error:.4f} |", flush=True)


if __name__ == "__main__":
    main()
