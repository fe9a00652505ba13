"""Frechet Gesture Distance: a 1-D convolutional autoencoder embeds motion windows, and the Frechet
distance compares the embeddings of real and generated windows (Yoon et al., SIGGRAPH Asia 2020; BEAT,
ECCV 2022, whose setting is 34-frame windows at 15 fps and a 300-d latent)."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from torch import nn

from ohgesture.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from ohgesture.metrics.errors import MetricError, finite_array
from ohgesture.metrics.frechet import frechet_distance
from ohgesture.progress import progress_bar

ENCODER_KIND = "fgd_motion_encoder"
VELOCITY_WEIGHT = 0.1
"""Weight of the velocity term in the autoencoder loss, as in BEAT's training of its FGD encoder."""
STD_FLOOR = 1e-6
"""Features whose spread is below this (joints that never move) are centred but not scaled."""


class MotionEncoder(nn.Module):
    """Autoencoder over normalised motion windows (B, T, D); its encoder gives the FGD embedding.

    Encoder: one convolution per entry of ``widths`` (kernel 3, LeakyReLU), the first at full rate and
    each later one halving the frame rate, then a linear map to ``latent``. The decoder mirrors it,
    upsampling linearly back to the window length. With the defaults it matches the size of BEAT's
    encoder (widths 300/600/600, latent 300); unlike BEAT's it has no batch normalisation, so an
    embedding does not depend on the batch statistics seen in training, and any window length works
    (BEAT's hard-codes 34 or 64 frames).

    The normalisation statistics (``mean``, ``std``, (D,)) are buffers saved beside the weights in the
    checkpoint's ``normalizer.safetensors``.
    """

    def __init__(self, features: int, window: int = 34, latent: int = 300,
                 widths: Sequence[int] = (300, 600, 600)):
        super().__init__()
        if features < 1 or window < 2 or latent < 1 or not widths:
            raise MetricError(f"an encoder needs features, window >= 2, latent and widths; got {features}, "
                              f"{window}, {latent}, {tuple(widths)}")
        self.features, self.window, self.latent, self.widths = features, window, latent, tuple(widths)
        lengths = [window]
        for _ in widths[1:]:
            lengths.append(math.ceil(lengths[-1] / 2))
        inputs = [features, *widths[:-1]]
        stages = [_conv(c_in, c_out, stride=1 if i == 0 else 2)
                  for i, (c_in, c_out) in enumerate(zip(inputs, widths, strict=True))]
        self.encoder = nn.Sequential(*stages, nn.Flatten(), nn.Linear(widths[-1] * lengths[-1], latent))
        ups = [nn.Sequential(nn.Upsample(size=lengths[i - 1], mode="linear"), _conv(widths[i], widths[i - 1]))
               for i in range(len(widths) - 1, 0, -1)]
        self.decoder = nn.Sequential(nn.Linear(latent, widths[-1] * lengths[-1]),
                                     nn.Unflatten(1, (widths[-1], lengths[-1])), *ups,
                                     nn.Conv1d(widths[0], features, kernel_size=3, padding=1))
        self.register_buffer("mean", torch.zeros(features), persistent=False)
        self.register_buffer("std", torch.ones(features), persistent=False)

    def config(self) -> dict:
        return {"kind": ENCODER_KIND, "features": self.features, "window": self.window,
                "latent": self.latent, "widths": list(self.widths)}

    def encode(self, normalised: torch.Tensor) -> torch.Tensor:
        """(B, T, D) normalised windows -> (B, latent)."""
        return self.encoder(normalised.transpose(1, 2))

    def forward(self, normalised: torch.Tensor) -> torch.Tensor:
        """(B, T, D) normalised windows -> their reconstruction (B, T, D)."""
        return self.decoder(self.encode(normalised)).transpose(1, 2)

    def normalise(self, windows: torch.Tensor) -> torch.Tensor:
        return (windows - self.mean) / self.std

    @torch.no_grad()
    def embed(self, windows, batch_size: int = 512) -> np.ndarray:
        """Raw windows (N, T, D) (or (N, T, J, C)) -> embeddings (N, latent)."""
        batches = self._batches(windows, batch_size)
        return np.concatenate([self.encode(self.normalise(batch)).cpu().numpy() for batch in batches])

    @torch.no_grad()
    def reconstruct(self, windows, batch_size: int = 512) -> np.ndarray:
        """Raw windows (N, T, D) -> their reconstruction in raw units (N, T, D)."""
        batches = self._batches(windows, batch_size)
        out = [self(self.normalise(batch)) * self.std + self.mean for batch in batches]
        return torch.cat(out).cpu().numpy()

    def _batches(self, windows, batch_size: int) -> list[torch.Tensor]:
        array = check_windows("windows", windows, self.window, self.features)
        device = self.mean.device
        return [torch.as_tensor(array[i:i + batch_size], dtype=torch.float32, device=device)
                for i in range(0, len(array), batch_size)]


def _conv(c_in: int, c_out: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv1d(c_in, c_out, kernel_size=3, stride=stride, padding=1),
                         nn.LeakyReLU(0.2))


def windows_of(sequence, length: int, stride: int) -> np.ndarray:
    """Windows of ``length`` frames every ``stride`` frames: (T, ...) -> (N, length, ...).

    A tail shorter than a full window is left out. Raises :class:`MetricError` when the sequence is
    shorter than one window.
    """
    array = np.asarray(sequence)
    if length < 1 or stride < 1:
        raise MetricError(f"window length and stride must be positive, not {length} and {stride}")
    if array.ndim < 1 or len(array) < length:
        raise MetricError(f"a sequence of {len(array) if array.ndim else 0} frames has no window of {length}")
    view = np.lib.stride_tricks.sliding_window_view(array, length, axis=0)[::stride]  # (N, ..., length)
    return np.ascontiguousarray(np.moveaxis(view, -1, 1))


def check_windows(name: str, windows, window: int | None = None, features: int | None = None,
                  minimum: int = 1) -> np.ndarray:
    """Windows (N, T, D), or (N, T, J, C) flattened to D = J * C, checked against an expected size and
    a minimum count."""
    array = finite_array(name, windows, ndim=(3, 4))
    array = array.reshape(*array.shape[:2], int(np.prod(array.shape[2:])))
    if len(array) < minimum:
        raise MetricError(f"{name}: {len(array)} given, at least {minimum} needed")
    if window is not None and array.shape[1] != window:
        raise MetricError(f"{name} are {array.shape[1]} frames long; the encoder takes {window}")
    if features is not None and array.shape[2] != features:
        raise MetricError(f"{name} have {array.shape[2]} features per frame; the encoder takes {features}")
    return array


def train_motion_encoder(windows, out_dir: str | os.PathLike, *, steps: int = 10000, batch_size: int = 128,
                         lr: float = 3e-4, seed: int = 0, latent: int = 300,
                         widths: Sequence[int] = (300, 600, 600), device: str | None = None,
                         progress: bool = True) -> MotionEncoder:
    """Train the FGD autoencoder on real windows (N, T, D), save it to ``out_dir`` and return it.

    Loss: ``L1(x_hat, x) + 0.1 * L1(dx_hat, dx)`` on normalised windows, ``dx`` the frame-to-frame
    difference (BEAT's reconstruction + velocity loss), Adam, random batches drawn with ``seed``. The
    per-feature mean and std of the given windows normalise every input, now and when the encoder is
    loaded. ``steps=0`` saves the initialised, untrained encoder.
    """
    array = check_windows("training windows", windows, minimum=2)
    device = device or ("cuda" if torch.cuda.is_available() else "cpu")
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        model = MotionEncoder(array.shape[2], array.shape[1], latent, widths)
    frames = array.reshape(-1, array.shape[2])
    model.mean.copy_(torch.from_numpy(frames.mean(axis=0)))
    model.std.copy_(torch.from_numpy(_spread(frames)))
    model.to(device)
    data = model.normalise(torch.as_tensor(array, dtype=torch.float32, device=device))
    optimizer = torch.optim.Adam(model.parameters(), lr=lr)
    generator = torch.Generator(device="cpu").manual_seed(seed)
    losses = []
    model.train()
    for _ in progress_bar(range(steps), desc="FGD encoder", disable=not progress, unit="step"):
        batch = data[torch.randint(len(data), (min(batch_size, len(data)),), generator=generator).to(device)]
        loss = autoencoder_loss(model(batch), batch)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    model.eval()
    config = {**model.config(), "training": {"steps": steps, "batch_size": batch_size, "lr": lr,
                                             "seed": seed, "windows": len(array)}}
    save_checkpoint(out_dir, config=config, weights=model.state_dict(),
                    normalizer={"mean": model.mean, "std": model.std},
                    trainer_state={"step": steps, "optimizer": optimizer.state_dict(), "losses": losses})
    return model


def autoencoder_loss(reconstruction: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """``L1(x_hat, x) + 0.1 * L1(x_hat[1:] - x_hat[:-1], x[1:] - x[:-1])`` over (B, T, D) windows."""
    position = nn.functional.l1_loss(reconstruction, target)
    velocity = nn.functional.l1_loss(reconstruction.diff(dim=1), target.diff(dim=1))
    return position + VELOCITY_WEIGHT * velocity


def _spread(frames: np.ndarray) -> np.ndarray:
    std = frames.std(axis=0)
    return np.where(std > STD_FLOOR, std, 1.0)


def load_motion_encoder(directory: str | os.PathLike, device: str = "cpu") -> MotionEncoder:
    """The encoder saved by :func:`train_motion_encoder`, in eval mode."""
    checkpoint = load_checkpoint(directory)
    config = checkpoint.config
    if config.get("kind") != ENCODER_KIND:
        raise CheckpointError(Path(directory), f"not an FGD motion encoder (kind {config.get('kind')!r})")
    if set(checkpoint.normalizer) != {"mean", "std"}:
        raise CheckpointError(Path(directory), "the FGD encoder checkpoint has no mean/std normalizer")
    model = MotionEncoder(config["features"], config["window"], config["latent"], config["widths"])
    try:
        model.load_state_dict(checkpoint.weights)
    except RuntimeError as error:
        raise CheckpointError(Path(directory), f"weights do not fit the config ({error})") from None
    model.mean.copy_(checkpoint.normalizer["mean"])
    model.std.copy_(checkpoint.normalizer["std"])
    return model.to(device).eval()


def fgd(real_windows, generated_windows, encoder: MotionEncoder) -> float:
    """FGD: the Frechet distance between encoder embeddings of real and generated windows (N, T, D).

    Both sets are normalised with the encoder's training statistics before encoding, as in BEAT.
    """
    real = check_windows("real windows", real_windows, encoder.window, encoder.features, minimum=2)
    generated = check_windows("generated windows", generated_windows, encoder.window, encoder.features,
                              minimum=2)
    return frechet_distance(encoder.embed(real), encoder.embed(generated))


def raw_fgd(real, generated) -> float:
    """Frechet distance between the per-frame features of real and generated motion, no encoder.

    Inputs are arrays whose last axis holds one frame's D features (sequences (T, D), windows
    (N, T, D)); every frame is one sample (reshape (T, J, C) to (T, J * C) first). Flattened windows
    would make a (T * D)-square covariance (4794-d for BEAT) that far outnumbers the windows of a test
    set, so this compares the distributions of poses, not of their dynamics.
    """
    real = finite_array("real motion", real, ndim=(2, 3))
    generated = finite_array("generated motion", generated, ndim=(2, 3))
    return frechet_distance(real.reshape(-1, real.shape[-1]), generated.reshape(-1, generated.shape[-1]))
