"""The OHGesture denoiser (thesis, Section 1.2; after DiffuseStyleGesture): predicts x0 from a noisy clip,
the diffusion step and the condition ``c = [s, e, a, v]``.

1. Global token ``z_tk`` (B, 256): [emotion -> 64, seed frames flattened -> 192] + timestep embedding.
2. Per frame: [noisy motion -> 256, audio -> 64 (+ text -> 64), z_tk] -> Linear -> 256.
3. Cross-local attention (window 11, rotary positions) -> Linear = ``h_t``.
4. Transformer encoder over ``[z_tk, h_t^1..M]`` (Eq. 1.8), rotary positions in every layer.
5. Linear decode of the frame tokens -> x0_hat (B, M, J, C).

Classifier-free guidance (Eq. 1.9) needs ``G(x_t, t, c_null)`` with ``c_null = [null, null, a, v]``: seed
and emotion have learned null embeddings, and training drops each to them with probability 0.1.

Unlike the public code, the cross-local attention works for any clip length (not only multiples of the
window), attention runs over frames rather than across the batch, and rotary positions enter every
attention layer's queries and keys (see ``layers.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import ClassVar, Literal

import torch
from torch import Tensor, nn
from torch.nn import functional

from ohgesture.conditioning import Conditioning
from ohgesture.diffusion import Schedule, q_sample, sample_timesteps
from ohgesture.errors import ConfigError
from ohgesture.models.embeddings import LabelEmbedding, TimestepEmbedding, bernoulli_drop
from ohgesture.models.geometric_loss import geometric_loss
from ohgesture.models.layers import LocalAttention, RotaryEncoderLayer, full_precision, visible_keys


@dataclass(frozen=True)
class OHGestureConfig:
    """The thesis' ZEGGS settings.

    latent: token width (Sections 1.2, "latent vector of dimension 256")
    layers, heads, ff, dropout: the Transformer encoder (8 layers, 4 heads, feed-forward 1024, 0.1)
    window: frames each frame sees in the cross-local attention (odd: centred on the frame)
    emotion_dim, seed_dim: widths of the emotion and seed parts of the global token; they sum to latent
    audio_dim, text_dim: widths of the per-frame audio and text projections (equal: text is added to audio)
    drop_seed, drop_emotion: training probabilities of replacing each by its null embedding (CFG)
    drop_both: training probability of dropping seed and emotion together, on top of the independent
        drops: the unconditional branch ``c_null`` that guidance subtracts (Eq. 1.9) would otherwise be
        trained on only drop_seed * drop_emotion (1 %) of the samples
    seed_frames: frames of the seed gesture (the last frames of the previous clip)
    velocity_weight, acceleration_weight: weights of the velocity and acceleration losses on x0_hat
        (``geometric_loss.py``; ours, not the thesis'); 0 turns them off
    """

    latent: int = 256
    layers: int = 8
    heads: int = 4
    ff: int = 1024
    dropout: float = 0.1
    window: int = 11
    emotion_dim: int = 64
    seed_dim: int = 192
    audio_dim: int = 64
    text_dim: int = 64
    drop_seed: float = 0.1
    drop_emotion: float = 0.1
    drop_both: float = 0.1
    seed_frames: int = 8
    velocity_weight: float = 0.0
    acceleration_weight: float = 0.0

    def __post_init__(self) -> None:
        if self.emotion_dim + self.seed_dim != self.latent:
            parts = f"emotion_dim + seed_dim = {self.emotion_dim} + {self.seed_dim}"
            raise ConfigError(f"{parts} must equal latent {self.latent}: they form the global token")
        if self.audio_dim != self.text_dim:
            raise ConfigError(f"text_dim {self.text_dim} != audio_dim {self.audio_dim}; they must match")
        if self.window < 1 or self.window % 2 == 0:
            raise ConfigError(f"window must be a positive odd number of frames, got {self.window}")
        for name in ("drop_seed", "drop_emotion", "drop_both"):
            if not 0 <= getattr(self, name) <= 1:
                raise ConfigError(f"{name} must be a probability in [0, 1], got {getattr(self, name)}")
        if self.latent % self.heads or (self.latent // self.heads) % 2:
            raise ConfigError(f"latent {self.latent} must split into {self.heads} heads of even size")


class OHGesture(nn.Module):
    """The OHGesture x0 denoiser: ``forward(x_t (B, M, J, C), t (B,), cond) -> x0_hat (B, M, J, C)``.

    ``audio_dim`` and ``text_dim`` are the widths of the incoming per-frame features (``text_dim`` 0: a
    model without text, always using the null text vector). ``num_speakers`` is taken for the shared
    constructor signature and kept for checks; OHGesture has no speaker condition.
    """

    prediction: ClassVar[Literal["x0", "eps"]] = "x0"
    seed_gesture: ClassVar[bool] = True  # the frames before the clip are a condition (EMoG inpaints them)
    # bfloat16 autocast on a CPU with AMX: 1.9x faster in batches of 16 (benchmarks/bench_batching.py)
    cpu_bf16_gain: ClassVar[bool] = True
    bfloat16_trunk: ClassVar[tuple[str, ...]] = ()  # none held in bfloat16: autocast (models/precision.py)

    def __init__(
        self,
        config: OHGestureConfig,
        num_joints: int,
        channels: int,
        audio_dim: int,
        text_dim: int,
        num_emotions: int,
        num_speakers: int,
    ):
        super().__init__()
        self.config = config
        self.num_joints, self.channels, self.num_speakers = num_joints, channels, num_speakers
        features, width = num_joints * channels, config.latent

        self.timestep = TimestepEmbedding(width)
        self.emotion = LabelEmbedding(num_emotions, config.emotion_dim)
        self.seed = nn.Linear(config.seed_frames * features, config.seed_dim)
        self.null_seed = nn.Parameter(0.02 * torch.randn(config.seed_dim))

        self.motion = nn.Linear(features, width)
        self.audio = nn.Linear(audio_dim, config.audio_dim)
        self.text = nn.Linear(text_dim, config.text_dim) if text_dim else None
        self.null_text = nn.Parameter(0.02 * torch.randn(config.text_dim))
        self.fuse = nn.Linear(2 * width + config.audio_dim, width)

        self.local = LocalAttention(width, config.heads, config.window, config.dropout)
        self.after_local = nn.Linear(width, width)
        self.encoder = nn.ModuleList(
            RotaryEncoderLayer(width, config.heads, config.ff, config.dropout) for _ in range(config.layers)
        )
        self.decode = nn.Linear(width, features)

    def forward(self, x_t: Tensor, t: Tensor, cond: Conditioning) -> Tensor:
        batch, frames = self.check_shapes(x_t, cond)
        z = self.global_token(t, cond)  # (B, W)
        fused = torch.cat(
            [self.motion(x_t.flatten(2)), self.speech(cond), z[:, None].expand(batch, frames, -1)], dim=-1
        )  # (B, M, 2W + Da)
        h = self.after_local(self.local(self.fuse(fused), cond.frame_mask))  # (B, M, W)
        tokens = torch.cat([z[:, None], h], dim=1)  # (B, 1 + M, W): Eq. 1.8's concat(z_tk || h_t)
        mask = self.encoder_mask(cond.frame_mask, frames + 1)
        for layer in self.encoder:
            tokens = layer(tokens, mask)
        return full_precision(self.decode, tokens[:, 1:]).view_as(x_t)  # float32 under autocast

    def global_token(self, t: Tensor, cond: Conditioning) -> Tensor:
        """z_tk = timestep embedding + [emotion (64), seed (192)], (B, W)."""
        emotion = self.emotion(cond.emotion, cond.drop_emotion)  # (B, 64)
        return self.timestep(t) + torch.cat([emotion, self.seed_embedding(cond)], dim=-1)

    def seed_embedding(self, cond: Conditioning) -> Tensor:
        """The flattened seed frames through a Linear, or the learned null seed where there is none, it is
        masked out, or dropped: (B, seed_dim)."""
        null = self.null_seed.expand(cond.batch_size, -1)
        if cond.seed is None:
            return null
        keep = torch.ones(cond.batch_size, dtype=torch.bool, device=null.device)
        if cond.seed_mask is not None:
            keep = keep & cond.seed_mask
        if cond.drop_seed is not None:
            keep = keep & ~cond.drop_seed
        return torch.where(keep[:, None], self.seed(cond.seed.flatten(1)), null)

    def speech(self, cond: Conditioning) -> Tensor:
        """Per-frame audio projection plus text projection (or the learned null text), (B, M, Da)."""
        audio = self.audio(cond.audio)
        if cond.text is None:
            return audio + self.null_text
        if self.text is None:
            raise ValueError("this OHGesture model was built without text features (text_dim 0) but got text")
        return audio + self.text(cond.text)

    @staticmethod
    def encoder_mask(frame_mask: Tensor | None, length: int) -> Tensor | None:
        """Full attention over ``[z_tk, frames]`` with padded frames hidden as keys, or None."""
        if frame_mask is None:
            return None
        valid = torch.cat([torch.ones_like(frame_mask[:, :1]), frame_mask], dim=1)  # (B, 1 + M)
        everything = torch.ones(length, length, dtype=torch.bool, device=frame_mask.device)
        return visible_keys(everything, valid)

    def check_shapes(self, x_t: Tensor, cond: Conditioning) -> tuple[int, int]:
        batch, frames = x_t.shape[:2]
        if x_t.shape[2:] != (self.num_joints, self.channels):
            expected = f"(B, M, {self.num_joints}, {self.channels})"
            raise ValueError(f"x_t has shape {tuple(x_t.shape)}, expected {expected}")
        if cond.audio.shape[:2] != (batch, frames):
            raise ValueError(f"audio has shape {tuple(cond.audio.shape)}, expected ({batch}, {frames}, Da)")
        seed_shape = (batch, self.config.seed_frames, self.num_joints, self.channels)
        if cond.seed is not None and cond.seed.shape != seed_shape:
            raise ValueError(f"seed has shape {tuple(cond.seed.shape)}, expected {seed_shape}")
        return batch, frames

    def training_loss(
        self, x0: Tensor, cond: Conditioning, schedule: Schedule, generator: torch.Generator | None = None
    ) -> dict[str, Tensor]:
        """One step of Algorithm 3, read as standard classifier-free training: t uniform, x_t = q_sample,
        seed and emotion each dropped to their null embeddings with probability 0.1 (independently),
        both together with ``drop_both`` (all on top of any drops already in ``cond``), one forward
        pass, Huber loss on x0 (masked by ``cond.frame_mask``). The gamma combination is applied at
        sampling time (Eq. 1.9)."""
        draw_on = generator.device if generator is not None else x0.device
        batch = x0.shape[0]
        step = sample_timesteps(batch, schedule.num_steps, generator, draw_on).to(x0.device)
        noise = torch.randn(x0.shape, generator=generator, device=draw_on).to(x0)
        x_t = q_sample(schedule, x0, step, noise)
        drop_seed, drop_emotion, drop_both = (
            bernoulli_drop(batch, p, draw_on, generator).to(x0.device)
            for p in (self.config.drop_seed, self.config.drop_emotion, self.config.drop_both)
        )
        dropped = replace(
            cond,
            drop_seed=joined(cond.drop_seed, drop_seed | drop_both),
            drop_emotion=joined(cond.drop_emotion, drop_emotion | drop_both),
        )
        x0_hat = self(x_t, schedule.timesteps.to(x0.device)[step], dropped)
        loss = masked_huber(x0_hat, x0, cond.frame_mask)
        geometric = geometric_loss(x0_hat, x0, cond.frame_mask, self.config.velocity_weight,
                                   self.config.acceleration_weight)
        return {"loss": loss + geometric, "huber_x0": loss.detach(), "geometric": geometric.detach()}


def joined(given: Tensor | None, drop: Tensor) -> Tensor:
    """(B,) bool: the random drops together with those the condition already has."""
    return drop if given is None else drop | given


def masked_huber(prediction: Tensor, target: Tensor, frame_mask: Tensor | None) -> Tensor:
    """Mean Huber (smooth L1, delta 1) loss over the frames that count (thesis, Algorithm 3 step 7)."""
    per_entry = functional.smooth_l1_loss(prediction, target, reduction="none")  # (B, M, J, C)
    if frame_mask is None:
        return per_entry.mean()
    weight = frame_mask.to(per_entry.dtype)[:, :, None, None].expand_as(per_entry)
    return (per_entry * weight).sum() / weight.sum().clamp(min=1)
