"""Training: one code path from a laptop CPU to many GPUs (``torchrun``, gloo on CPU, NCCL on GPUs).

AdamW with linear warmup then cosine decay, gradient clipping, EMA weights, bf16 autocast on GPUs,
checkpoints every ``checkpoint_every`` steps and at the end (the directory format of
:mod:`ohgesture.checkpoint`, written atomically), TensorBoard logs and a progress bar.

Reproducible by construction: the windows of step ``s`` are positions ``s*B .. (s+1)*B`` of a stream of
per-epoch permutations seeded by ``train.seed``, cut into chunks of ``micro_batch``; every random draw of
chunk ``k`` (timesteps, noise, condition dropout, dropout) comes from a generator seeded by
``(seed, s, k)``. So ``--resume`` continues the very same loss curve, and K processes with one chunk each
compute what one process accumulating K chunks computes.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch import Tensor, nn
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, Sampler

from ohgesture.atomic import atomic_write_text
from ohgesture.checkpoint import TRAINER_STATE, CheckpointError, load_checkpoint, save_checkpoint
from ohgesture.conditioning import Conditioning
from ohgesture.config import to_dict
from ohgesture.data.compatibility import stale_speech_features
from ohgesture.data.windows import Cache, WindowDataset, WindowSettings
from ohgesture.diffusion import Schedule, make_schedule
from ohgesture.diffusion.threshold import data_percentile
from ohgesture.errors import OhgestureError
from ohgesture.models.registry import build_model
from ohgesture.motion import read_bvh
from ohgesture.progress import progress_bar
from ohgesture.training_config import TrainConfig

CHECKPOINT = "checkpoint"
COMPATIBILITY_KEYS = ("model", "representation", "joints", "dims", "audio_features")


class TrainingError(OhgestureError):
    """Training cannot go on (a NaN loss, a batch size that does not divide, ...)."""


@dataclass(frozen=True)
class Process:
    """This process's place in a (possibly distributed) run."""

    rank: int
    world: int
    device: torch.device

    @property
    def main(self) -> bool:
        return self.rank == 0


def start_process() -> Process:
    """Join the torchrun group when ``WORLD_SIZE`` > 1 (NCCL on GPUs, gloo on CPU); else a lone process."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    cuda = torch.cuda.is_available()
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if cuda else "gloo")
    rank = dist.get_rank() if world > 1 else 0
    local = int(os.environ.get("LOCAL_RANK", "0"))
    device = torch.device(f"cuda:{local}") if cuda else torch.device("cpu")
    if cuda:
        torch.cuda.set_device(device)
    return Process(rank, world, device)


def chunk_seed(seed: int, step: int, chunk: int) -> int:
    """The seed of every random draw of one chunk of one step."""
    return int(np.random.SeedSequence([seed, step, chunk]).generate_state(1)[0])


def step_windows(step: int, batch_size: int, num_windows: int, seed: int) -> list[tuple[int, int]]:
    """(window index, epoch) of the ``batch_size`` windows of ``step``: a stream of per-epoch permutations."""
    positions = np.arange(step * batch_size, (step + 1) * batch_size)
    epochs, offsets = positions // num_windows, positions % num_windows
    orders = {int(e): np.random.default_rng([seed, int(e)]).permutation(num_windows)
              for e in np.unique(epochs)}
    return [(int(orders[int(e)][o]), int(e)) for e, o in zip(epochs, offsets, strict=True)]


class ChunkSampler(Sampler):
    """Yields this process's chunks (lists of dataset keys), step after step from ``start``."""

    def __init__(self, start: int, stop: int, config: TrainConfig, num_windows: int, process: Process):
        self.start, self.stop, self.config = start, stop, config
        self.num_windows, self.process = num_windows, process

    def __iter__(self) -> Iterator[list[tuple[int, int]]]:
        train = self.config.train
        micro = micro_batch(train, self.process.world)
        for step in range(self.start, self.stop):
            keys = step_windows(step, train.batch_size, self.num_windows, train.seed)
            for chunk in range(self.process.rank, train.batch_size // micro, self.process.world):
                yield keys[chunk * micro:(chunk + 1) * micro]

    def __len__(self) -> int:
        return (self.stop - self.start) * chunks_per_process(self.config.train, self.process.world)


def micro_batch(train, world: int) -> int:
    micro = train.micro_batch or train.batch_size // world
    chunks = train.batch_size // max(micro, 1)
    if micro < 1 or train.batch_size % micro or chunks % world:
        raise TrainingError(f"train.batch_size {train.batch_size} cannot be split into chunks of "
                            f"{micro} over {world} processes")
    return micro


def chunks_per_process(train, world: int) -> int:
    return train.batch_size // micro_batch(train, world) // world


class LossModule(nn.Module):
    """The model's training loss as a forward pass, so DistributedDataParallel sees it."""

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model

    def forward(self, x0: Tensor, cond: Conditioning, schedule: Schedule, generator: torch.Generator):
        return self.model.training_loss(x0, cond, schedule, generator)


def batch_inputs(batch: dict[str, Tensor], device: torch.device,
                 seed_frames: int) -> tuple[Tensor, Conditioning]:
    """(x0, condition) on ``device`` from a collated batch of windows."""
    moved = {key: value.to(device) for key, value in batch.items()}
    cond = Conditioning(
        audio=moved["audio"], text=moved.get("text"), emotion=moved["emotion"], speaker=moved["speaker"],
        seed=moved["seed"] if seed_frames else None, seed_mask=moved["has_seed"] if seed_frames else None,
        frame_mask=moved["mask"])
    return moved["motion"], cond


def model_dims(cache: Cache, config: TrainConfig) -> dict[str, int]:
    features = cache.index["features"]
    audio = [name for name in config.data.audio_features if name in features]
    if not audio:
        raise TrainingError(f"{cache.folder}: the cache has none of the audio features "
                            f"{', '.join(config.data.audio_features)}")
    stale = stale_speech_features(cache.index.get("version"), audio)
    if stale:
        raise TrainingError(f"{cache.folder}: {stale}; run preprocess again")
    joints, channels = features["motion"]
    return {"num_joints": joints, "channels": channels, "audio_dim": sum(features[n][0] for n in audio),
            "text_dim": features["text"][0] if config.data.text and "text" in features else 0,
            "num_emotions": len(cache.label_names()), "num_speakers": max(len(cache.index["speakers"]), 1)}


def run_config(config: TrainConfig, cache: Cache) -> dict[str, Any]:
    """What a checkpoint records: the training config and every fact about the data it needs to be used."""
    features = cache.index["features"]
    model_skeleton = read_bvh(cache.folder / "skeleton.bvh").skeleton
    return {
        "format": "ohgesture-gesture-model",
        "model": config.model.name,
        "train_config": to_dict(config),
        "dims": model_dims(cache, config),
        "fps": cache.fps,
        "representation": cache.index["representation"],
        "joints": model_skeleton.names,
        "labels": cache.index["labels"],
        "speakers": cache.index["speakers"],
        "audio_features": [n for n in config.data.audio_features if n in features],
        "text": bool(config.data.text and "text" in features),
        "preprocess": cache.index["settings"],
        "cache_version": cache.index.get("version"),
        "acoustic_settings": cache.index.get("acoustic_settings"),
        "clip_frames": config.data.clip_frames,
        "seed_frames": config.seed_frames,
        "dataset": cache.index["dataset"],
    }


def motion_bound(dataset: WindowDataset, windows: int = 256, percentile: float = 0.995) -> float:
    """The ``percentile`` of the normalised training motion's |x0| over up to ``windows`` windows spread
    over the split: the bound of the dynamic thresholding eps models are sampled with."""
    picks = np.unique(np.linspace(0, len(dataset) - 1, min(windows, len(dataset))).round().astype(int))
    return data_percentile(torch.stack([dataset[int(i)]["motion"] for i in picks]), percentile)


def changed_model_settings(before: dict[str, Any], now: dict[str, Any]) -> list[str]:
    """``"key old -> new"`` for each setting of the model family that differs between two run records.
    Settings that change no weight shape (prediction, audio_window, dropout) would otherwise resume
    silently on another model. A setting only one record has (added to the code since) is not compared."""
    old, new = (record["train_config"]["model"][record["model"]] for record in (before, now))
    shared = sorted(old.keys() & new.keys())
    return [f"{key} {old[key]!r} -> {new[key]!r}" for key in shared if old[key] != new[key]]


def learning_rate_factor(step: int, train) -> float:
    """Linear warmup to 1, then cosine decay to ``min_lr_ratio`` at ``steps``."""
    if step < train.warmup_steps:
        return (step + 1) / train.warmup_steps
    progress = min((step - train.warmup_steps) / max(train.steps - train.warmup_steps, 1), 1.0)
    return train.min_lr_ratio + (1 - train.min_lr_ratio) * 0.5 * (1 + math.cos(math.pi * progress))


class Trainer:
    """Train ``config`` on the cache at ``data`` into the run folder ``out``."""

    def __init__(self, config: TrainConfig, data: str | Path, out: str | Path, *, resume: bool = False,
                 process: Process | None = None):
        self.config = config
        self.out = Path(out)
        self.process = process or start_process()
        self.cache = Cache(data)
        self.settings = WindowSettings(
            clip_frames=config.data.clip_frames, stride=config.data.stride, seed_frames=config.seed_frames,
            variable_length=config.data.variable_length, min_fraction=config.data.min_fraction,
            audio_features=config.data.audio_features, text=config.data.text,
            audio_lookahead=config.data.audio_lookahead)
        self.dataset = WindowDataset(self.cache, "train", self.settings, seed=config.train.seed)
        self.record = {**run_config(config, self.cache), "x0_bound": motion_bound(self.dataset)}
        torch.manual_seed(config.train.seed)
        model = build_model(config.model.name, config.model.family, **self.record["dims"])
        self.model = model.to(self.process.device)
        self.ema = {k: v.detach().clone() for k, v in self.model.state_dict().items()}
        self.optimizer = torch.optim.AdamW(self.model.parameters(), lr=config.train.lr,
                                           weight_decay=config.train.weight_decay)
        self.scheduler = torch.optim.lr_scheduler.LambdaLR(
            self.optimizer, lambda step: learning_rate_factor(step, config.train))
        self.schedule = make_schedule(config.diffusion.schedule, config.diffusion.steps)
        self.step = 0
        self.history: list[float] = []
        if resume:
            self._resume()

    @property
    def checkpoint_dir(self) -> Path:
        return self.out / CHECKPOINT

    def _resume(self) -> None:
        checkpoint = load_checkpoint(self.checkpoint_dir)
        for key in COMPATIBILITY_KEYS:
            if checkpoint.config.get(key) != self.record[key]:
                raise CheckpointError(self.checkpoint_dir, f"was trained with another {key} "
                                      f"({checkpoint.config.get(key)!r}), not {self.record[key]!r}")
        changed = changed_model_settings(checkpoint.config, self.record)
        if changed:
            raise CheckpointError(self.checkpoint_dir,
                                  f"was trained with other model settings: {', '.join(changed)}")
        state = checkpoint.trainer_state()
        if state is None:
            raise CheckpointError(self.checkpoint_dir, f"has no {TRAINER_STATE} to resume from")
        self.model.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.scheduler.load_state_dict(state["scheduler"])
        self.ema = {k: v.to(self.process.device) for k, v in checkpoint.weights.items()}
        self.step = int(state["step"])
        self.history = list(state["history"])

    def fit(self, stop_after: int | None = None, max_minutes: float | None = None) -> list[float]:
        """Train to ``train.steps`` (or step ``stop_after``, or for ``max_minutes``); return loss per step."""
        train = self.config.train
        stop = min(train.steps, stop_after or train.steps)
        if self.step >= stop:
            return self.history
        network = LossModule(self.model)
        if self.process.world > 1:
            ids = [self.process.device.index] if self.process.device.type == "cuda" else None
            network = DistributedDataParallel(network, device_ids=ids, find_unused_parameters=True)
        loader = DataLoader(self.dataset, batch_sampler=ChunkSampler(self.step, stop, self.config,
                                                                     len(self.dataset), self.process),
                            num_workers=self.config.data.num_workers)
        batches = iter(loader)
        writer = self._writer()
        bar = progress_bar(total=stop, initial=self.step, desc=f"train {self.config.model.name}", unit="step",
                   disable=not self.process.main)
        started = time.monotonic()
        try:
            while self.step < stop:
                loss = self._train_step(network, batches)
                self.history.append(loss)
                bar.set_postfix(loss=f"{loss:.4f}", lr=f"{self.scheduler.get_last_lr()[0]:.2e}")
                bar.update(1)
                if writer is not None and self.step % train.log_every == 0:
                    writer.add_scalar("loss/train", loss, self.step)
                    writer.add_scalar("lr", self.scheduler.get_last_lr()[0], self.step)
                out_of_time = max_minutes is not None and time.monotonic() - started > 60 * max_minutes
                if self.step % train.checkpoint_every == 0 or self.step == stop or self._agree(out_of_time):
                    self.save()
                    if out_of_time:
                        break
        finally:
            bar.close()
            if writer is not None:
                writer.close()
        return self.history

    def _train_step(self, network: nn.Module, batches: Iterator[dict[str, Tensor]]) -> float:
        train = self.config.train
        self.model.train()
        self.optimizer.zero_grad(set_to_none=True)
        chunks = chunks_per_process(train, self.process.world)
        total = torch.zeros((), device=self.process.device)
        for index in range(chunks):
            chunk = self.process.rank + index * self.process.world
            x0, cond = batch_inputs(next(batches), self.process.device, self.config.seed_frames)
            seed = chunk_seed(train.seed, self.step, chunk)
            torch.manual_seed(seed)  # dropout
            generator = torch.Generator(self.process.device).manual_seed(seed)
            last = index == chunks - 1
            sync = contextlib.nullcontext() if last or self.process.world == 1 else network.no_sync()
            with sync, self._autocast():
                loss = network(x0, cond, self.schedule, generator)["loss"] / chunks
            loss.backward()
            total += loss.detach()
        if self.process.world > 1:
            dist.all_reduce(total)
            total /= self.process.world
        value = float(total)
        if not math.isfinite(value):
            kept = self.checkpoint_dir if self.checkpoint_dir.exists() else "none yet"
            raise TrainingError(f"loss is {value} at step {self.step}: training stopped "
                                f"(last good checkpoint: {kept})")
        nn.utils.clip_grad_norm_(self.model.parameters(), train.grad_clip)
        self.optimizer.step()
        self.scheduler.step()
        self._update_ema()
        self.step += 1
        return value

    @torch.no_grad()
    def _update_ema(self) -> None:
        decay = min(self.config.train.ema_decay, (1 + self.step) / (10 + self.step))
        for name, value in self.model.state_dict().items():
            if value.dtype.is_floating_point:
                self.ema[name].mul_(decay).add_(value.detach(), alpha=1 - decay)
            else:
                self.ema[name].copy_(value)

    def _autocast(self):
        cuda = self.process.device.type == "cuda" and self.config.train.bf16
        return torch.autocast("cuda", dtype=torch.bfloat16) if cuda else contextlib.nullcontext()

    def _agree(self, flag: bool) -> bool:
        """All processes stop together: any one's ``flag`` counts for all."""
        if self.process.world == 1:
            return flag
        value = torch.tensor(float(flag), device=self.process.device)
        dist.all_reduce(value, op=dist.ReduceOp.MAX)
        return bool(value.item())

    def _writer(self):
        if not self.process.main:
            return None
        from torch.utils.tensorboard import SummaryWriter

        return SummaryWriter(str(self.out / "logs"))

    def save(self) -> None:
        """Write the checkpoint directory (process 0), then wait for it (all processes)."""
        if self.process.main:
            statistics = {k: torch.from_numpy(np.asarray(v)) for k, v in self.cache.statistics.items()}
            state = {"step": self.step, "model": self.model.state_dict(), "history": self.history,
                     "optimizer": self.optimizer.state_dict(), "scheduler": self.scheduler.state_dict()}
            record = {**self.record, "trained_steps": self.step}  # info reads it without the trainer state
            save_checkpoint(self.checkpoint_dir, config=record, weights=self.ema, normalizer=statistics,
                            skeleton=read_bvh(self.cache.folder / "full_skeleton.bvh").skeleton,
                            trainer_state=state)
            atomic_write_text(self.out / "losses.json", json.dumps(self.history))
        if self.process.world > 1:
            dist.barrier()
