"""Adaptive layer normalisation and the fusion block built on it (EMoG Sec. 3.3, Eq. 3-4, Figure 6).

A condition vector ``c`` (the sum of the timestep, speaker and, in EMoG's best variant, emotion
embeddings) sets the scale and shift of a parameter-free LayerNorm, and a gate on each residual branch,
as in DiT's adaLN-Zero (Peebles & Xie 2023): every projection of ``c`` starts at zero, so every block
starts as the identity and the condition's influence is learned from there.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import partial

from torch import Tensor, nn
from torch.nn import functional


def zero_linear(in_features: int, out_features: int) -> nn.Linear:
    """A linear map that starts at exactly zero (adaLN-Zero)."""
    linear = nn.Linear(in_features, out_features)
    nn.init.zeros_(linear.weight)
    nn.init.zeros_(linear.bias)
    return linear


class AdaLN(nn.Module):
    """``x' = gamma * LayerNorm(x) + beta`` with ``gamma = 1 + f(c)``, ``beta = h(c)`` (EMoG Eq. 3-4).

    ``f`` and ``h`` are linear maps of ``SiLU(c)``, stacked in one layer; writing gamma as ``1 + f`` makes
    the zero start an unmodulated LayerNorm. The modulation is the same for every token: the condition
    acts on the whole sequence, "agnostic to temporal location".
    """

    def __init__(self, dim: int, cond_dim: int):
        super().__init__()
        self.norm = nn.LayerNorm(dim, elementwise_affine=False, eps=1e-6)
        self.modulation = nn.Sequential(nn.SiLU(), zero_linear(cond_dim, 2 * dim))

    def forward(self, x: Tensor, cond: Tensor) -> Tensor:  # (B, N, D), (B, Dc) -> (B, N, D)
        scale, shift = self.modulation(cond)[:, None].chunk(2, dim=-1)  # each (B, 1, D)
        return self.norm(x) * (1 + scale) + shift


class GatedResidual(nn.Module):
    """``x + g(c) * branch(AdaLN(x, c))``: one sublayer of an AdaLN block, its output gated per channel."""

    def __init__(self, dim: int, cond_dim: int, dropout: float):
        super().__init__()
        self.adaln = AdaLN(dim, cond_dim)
        self.gate = nn.Sequential(nn.SiLU(), zero_linear(cond_dim, dim))
        self.dropout = nn.Dropout(dropout)

    def forward(self, x: Tensor, cond: Tensor, branch: Callable[[Tensor], Tensor]) -> Tensor:
        gate = self.gate(cond)[:, None]  # (B, 1, D)
        return x + gate * self.dropout(branch(self.adaln(x, cond)))


def attend(
    attention: nn.MultiheadAttention, query: Tensor, context: Tensor, hidden: Tensor | None
) -> Tensor:
    """Multi-head attention of ``query`` (B, N, D) over ``context`` (B, M, Dk) with the weights of
    ``attention``. ``hidden`` is True where a key is hidden: (B, M) for keys hidden from every query
    (padding), or (B, N, M) per query.

    The same computation as ``attention(query, context, context)``, batch first throughout on
    ``scaled_dot_product_attention``: the module's own forward turns a cross-attention (and any
    attention outside its inference fast path) sequence-first and projects the transposed tensors,
    which copies them, and in bfloat16 copies the weights once per frame."""
    heads, dim = attention.num_heads, attention.embed_dim
    batch, length, _ = query.shape
    if attention.in_proj_weight is not None and query is context:  # self-attention: one product
        qkv = functional.linear(query, attention.in_proj_weight, attention.in_proj_bias)  # (B, N, 3D)
        q, k, v = qkv.view(batch, length, 3, heads, dim // heads).permute(2, 0, 3, 1, 4)
    else:
        q_bias, k_bias, v_bias = attention.in_proj_bias.chunk(3)
        weights = (attention.in_proj_weight.chunk(3) if attention.in_proj_weight is not None else
                   (attention.q_proj_weight, attention.k_proj_weight, attention.v_proj_weight))
        q, k, v = (functional.linear(x, w, b).unflatten(-1, (heads, dim // heads)).transpose(1, 2)
                   for x, w, b in zip((query, context, context), weights, (q_bias, k_bias, v_bias),
                                      strict=True))  # (B, H, L, D/H) each
    visible = None
    if hidden is not None and hidden.any():
        visible = ~(hidden[:, None, None] if hidden.ndim == 2 else hidden[:, None])  # (B, 1, N | 1, M)
    dropout = attention.dropout if attention.training else 0.0
    attended = functional.scaled_dot_product_attention(q, k, v, attn_mask=visible, dropout_p=dropout)
    return attention.out_proj(attended.transpose(1, 2).reshape(batch, length, dim))


class AdaLNFusionBlock(nn.Module):
    """One fusion layer: AdaLN -> self-attention, AdaLN -> cross-attention over each context in turn,
    AdaLN -> feed-forward; every sublayer a gated residual under the condition ``c``.

    ``context_dims`` are the widths of the key/value sequences the block reads by cross-attention
    (EMoG Eq. 5-6): the projected audio, and the emotion embedding in the cross-attention variant.
    """

    def __init__(
        self, dim: int, cond_dim: int, heads: int, ff_mult: int, dropout: float, context_dims: Sequence[int]
    ):
        super().__init__()
        self.self_attention = nn.MultiheadAttention(dim, heads, dropout=dropout, batch_first=True)
        self.cross_attentions = nn.ModuleList(
            nn.MultiheadAttention(dim, heads, dropout=dropout, kdim=d, vdim=d, batch_first=True)
            for d in context_dims
        )
        self.feed_forward = nn.Sequential(
            nn.Linear(dim, ff_mult * dim), nn.GELU(), nn.Dropout(dropout), nn.Linear(ff_mult * dim, dim)
        )
        self.residuals = nn.ModuleList(
            GatedResidual(dim, cond_dim, dropout) for _ in range(len(context_dims) + 2)
        )

    def forward(
        self,
        x: Tensor,
        cond: Tensor,
        contexts: Sequence[Tensor],
        padding: Tensor | None = None,
        hidden_keys: Sequence[Tensor | None] | None = None,
    ) -> Tensor:
        """x (B, N, D), cond (B, Dc), contexts [(B, M_k, D_k)]; ``padding`` (B, N) True on tokens to
        ignore, ``hidden_keys`` the hidden keys of each context, (B, M_k) or per query (B, N, M_k)
        (see ``attend``). Returns (B, N, D)."""
        hidden_keys = hidden_keys or [None] * len(contexts)
        first, *middle, last = self.residuals
        x = first(x, cond, lambda h: attend(self.self_attention, h, h, padding))
        for residual, attention, context, hidden in zip(
            middle, self.cross_attentions, contexts, hidden_keys, strict=True
        ):
            x = residual(x, cond, partial(attend, attention, context=context, hidden=hidden))
        return last(x, cond, self.feed_forward)
