"""Attention blocks with rotary relative positions: local (banded) self-attention and a Transformer
encoder layer, both on torch's ``scaled_dot_product_attention``.

Rotary embeddings (Su et al., RoFormer, 2021) rotate each query and key by an angle proportional to its
position, so the score of query i with key j depends on ``i - j`` only: relative positions for any
length, with no table to outgrow. Written here in a few lines, since torch has none and an extra
package for one function is not worth it.
"""

from __future__ import annotations

import functools

import torch
from torch import Tensor, nn
from torch.nn import functional


def rotary(x: Tensor, positions: Tensor, base: float = 10000.0) -> Tensor:
    """Rotate feature pairs ``(x_k, x_{k + d/2})`` of ``x`` (..., L, d) by ``positions * base^(-2k/d)``.

    ``positions`` (L,) may be any real numbers; ``d`` must be even. Norms are kept, and
    ``<rotary(q, i), rotary(k, j)>`` is a function of ``q, k`` and ``i - j`` alone (RoFormer Eq. 16).
    """
    cos, sin = rotation_angles(positions.to(x.device), x.shape[-1], base)
    return rotate(x, cos.to(x.dtype), sin.to(x.dtype))


def rotation_angles(positions: Tensor, dim: int, base: float = 10000.0) -> tuple[Tensor, Tensor]:
    """(cos, sin), each (L, dim/2) float32, of the angles ``positions * base^(-2k/dim)``."""
    half = dim // 2
    frequencies = base ** (-torch.arange(half, device=positions.device, dtype=torch.float32) / half)
    angles = positions.to(torch.float32)[:, None] * frequencies  # (L, d/2)
    return angles.cos(), angles.sin()


@functools.lru_cache(maxsize=32)
def frame_rotation(length: int, dim: int, device: torch.device, dtype: torch.dtype) -> tuple[Tensor, Tensor]:
    """:func:`rotation_angles` of the positions ``0..length-1``, computed once per shape: every layer
    of every denoising step asks for the same table (recomputing it was a fifth of a forward pass).
    Made outside inference mode, so that a table first built while sampling can serve training too."""
    with torch.inference_mode(False):
        cos, sin = rotation_angles(torch.arange(length, device=device), dim)
        return cos.to(dtype), sin.to(dtype)


def rotate(x: Tensor, cos: Tensor, sin: Tensor) -> Tensor:
    """Rotate the pairs ``(x_k, x_{k + d/2})`` of ``x`` (..., L, d) by the angles of ``cos, sin`` (L, d/2)."""
    half = x.shape[-1] // 2
    first, second = x[..., :half], x[..., half:]
    return torch.cat([first * cos - second * sin, first * sin + second * cos], dim=-1)


def full_precision(module: nn.Module, *inputs: Tensor) -> Tensor:
    """``module(*inputs)`` in float32 with autocast off. For the output head (final norm and
    projection): under bf16 autocast the output would keep bf16's 3 significant digits, and an eps
    model's x0 = (x_t - sqrt(1 - abar) eps) / sqrt(abar) (EMoG Eq. 7) multiplies that rounding error
    by up to ~157 at the noisiest steps of the linear schedule, in L_rec and at sampling."""
    device = inputs[0].device.type
    if not torch.is_autocast_enabled(device):  # nothing to undo (sampling): skip the context's cost
        return module(*(x.float() for x in inputs))
    with torch.autocast(device, enabled=False):
        return module(*(x.float() for x in inputs))


class Float32LayerNorm(nn.LayerNorm):
    """A LayerNorm that normalises in float32 under autocast, as CUDA autocast does for LayerNorm
    (CPU autocast would keep bf16): the post-norm of the last encoder layer is the output head's."""

    def forward(self, x: Tensor) -> Tensor:
        return full_precision(super().forward, x)


def band_mask(length: int, window: int, device: torch.device | None = None) -> Tensor:
    """(L, L) bool, True where ``|i - j| <= window // 2``: each frame sees the ``window`` frames centred
    on it (fewer at the ends), whatever the length."""
    index = torch.arange(length, device=device)
    return (index[:, None] - index[None, :]).abs() <= window // 2


def visible_keys(allowed: Tensor, key_valid: Tensor | None) -> Tensor:
    """Combine a (L, L) attention pattern with (B, L) valid keys into (B, 1, L, L), True = may attend.

    Every query keeps its own key, so no row is empty (which would give NaN); a valid query never sees
    an invalid key, so padding cannot change the valid frames' outputs.
    """
    if key_valid is None:
        return allowed
    itself = torch.eye(allowed.shape[-1], dtype=torch.bool, device=allowed.device)
    return (allowed & key_valid[:, None, None, :]) | itself


class RotarySelfAttention(nn.Module):
    """Multi-head self-attention with rotary positions on queries and keys (values are not rotated).

    The tokens sit at positions ``0..L-1``: rotary scores depend on offsets only, so any other start
    would give the same output."""

    def __init__(self, width: int, heads: int, dropout: float):
        super().__init__()
        if width % heads or (width // heads) % 2:
            raise ValueError(f"width {width} must split into {heads} heads of even size")
        self.heads = heads
        self.dropout = dropout
        self.qkv = nn.Linear(width, 3 * width)
        self.out = nn.Linear(width, width)

    def forward(self, x: Tensor, mask: Tensor | None = None) -> Tensor:
        """x (B, L, W), mask broadcastable to (B, H, L, L) with True = may attend."""
        batch, length, width = x.shape
        qkv = self.qkv(x).view(batch, length, 3, self.heads, width // self.heads).permute(2, 0, 3, 1, 4)
        cos, sin = frame_rotation(length, width // self.heads, x.device, qkv.dtype)
        q, k = rotate(qkv[:2], cos, sin)  # (B, H, L, W/H) each: queries and keys in one pass
        v = qkv[2]
        dropout = self.dropout if self.training else 0.0
        attended = functional.scaled_dot_product_attention(q, k, v, attn_mask=mask, dropout_p=dropout)
        return self.out(attended.transpose(1, 2).reshape(batch, length, width))


class LocalAttention(nn.Module):
    """Self-attention restricted to a window of frames around each frame (OHGesture's cross-local
    attention, window 11), with rotary relative positions.

    The band is an exact mask over the whole sequence, so any length works: the public DSG/OHGesture
    code splits the sequence into blocks of the window size and silently assumes the length is a
    multiple of it. ``key_valid`` (B, L) hides padded frames.
    """

    def __init__(self, width: int, heads: int, window: int, dropout: float):
        super().__init__()
        self.window = window
        self.attention = RotarySelfAttention(width, heads, dropout)

    def forward(self, x: Tensor, key_valid: Tensor | None = None) -> Tensor:  # (B, L, W) -> (B, L, W)
        length = x.shape[1]
        mask = visible_keys(band_mask(length, self.window, x.device), key_valid)
        return self.attention(x, mask)


class RotaryEncoderLayer(nn.Module):
    """A Transformer encoder layer (self-attention, then GELU feed-forward, each with a residual and
    post-LayerNorm as in ``nn.TransformerEncoderLayer``'s default) whose attention uses rotary positions.

    Batch-first throughout: the public OHGesture code hands sequence-first tensors to a batch_first
    encoder, which makes it attend across the batch instead of across the frames.
    """

    def __init__(self, width: int, heads: int, feedforward: int, dropout: float):
        super().__init__()
        self.attention = RotarySelfAttention(width, heads, dropout)
        self.feedforward = nn.Sequential(
            nn.Linear(width, feedforward),
            nn.GELU(),
            nn.Dropout(dropout),
            nn.Linear(feedforward, width),
        )
        self.norm_attention = Float32LayerNorm(width)
        self.norm_feedforward = Float32LayerNorm(width)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x: Tensor, mask: Tensor | None = None) -> Tensor:  # (B, L, W)
        x = self.norm_attention(x + self.dropout(self.attention(x, mask)))
        return self.norm_feedforward(x + self.dropout(self.feedforward(x)))
