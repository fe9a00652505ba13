"""The EMoG denoiser (Yin et al. 2023): the JCFormer predicts the noise eps of a noisy clip, given the
diffusion step, the speech, the speaker and an emotion that by default it reads from the speech itself.

1. Joint-aware Transformer (Sec. 3.4): per joint, one linear map over the N frames removes the time
   axis; C -> 64; J joint tokens after a learnable correlation token, sinusoidal joint positions;
   L_s layers. The correlation token's output summarises the pose correlations of the whole clip.
2. Temporal-aware Transformer: frames as tokens, J*C -> 512, learnable frame positions.
3. The correlation summary, projected to 512, is added to every frame (broadcast).
4. Fusion, L layers: AdaLN (timestep + speaker + emotion, Eq. 3-4) -> self-attention -> cross-attention
   over the audio (projected to 128) -> feed-forward. Linear -> J*C.
5. Emotion classifier (Sec. 3.3): audio projection mean-pooled over the frames -> linear -> logits.

The clip length is fixed (``clip_frames``) by step 1's linear map over frames. Shorter clips and masked
frames (the paper's variable-length training) are zero-padded and hidden from every attention, so the
valid frames' output does not depend on what the invalid frames hold. EMoG takes no seed gesture and no
transcript: seed poses and body-part editing are inpainting at sampling time (``diffusion.Known``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import ClassVar, Literal

import torch
from torch import Tensor, nn
from torch.nn import functional

from ohgesture.conditioning import Conditioning
from ohgesture.diffusion import Schedule, predict_x0, q_sample, sample_timesteps, training_target
from ohgesture.errors import ConfigError
from ohgesture.models.adaln import AdaLN, AdaLNFusionBlock
from ohgesture.models.embeddings import LabelEmbedding, TimestepEmbedding, bernoulli_drop, sinusoidal
from ohgesture.models.geometric_loss import geometric_loss
from ohgesture.models.layers import full_precision

EMOTION_INTEGRATIONS = ("adaln", "cross_attention", "in_context")
PREDICTIONS = ("eps", "x0", "v")


@dataclass(frozen=True)
class EMoGConfig:
    """The paper's BEAT settings (Sec. 4.1 and the supplement).

    clip_frames: N, frames per clip (34 at 15 fps); fixed, since the joint-aware Transformer maps them
        linearly to one value per joint channel
    joint_dim, joint_layers: width and depth L_s of the joint-aware Transformer (64, 4)
    temporal_dim: width of the temporal-aware Transformer and of the fusion layers (512)
    temporal_layers: depth of the temporal-aware Transformer; the paper does not give it, we use L_s
    layers, heads, ff_mult, dropout: the fusion layers (L = 8), attention heads of every Transformer,
        feed-forward width as a multiple of the token width, dropout
    audio_dim: width the audio features are projected to before the cross-attention and the classifier
    audio_window: how many frames of audio on either side of its own each frame's cross-attention sees;
        None lets every frame see the whole clip (the paper's plain cross-attention). A window makes the
        timing of the speech a given instead of something to learn: a small model trained for minutes
        does not learn it through full attention (see docs/models.md)
    emotion_integration: how the emotion enters (Table 2): "adaln" (the paper's best), "cross_attention"
        (the emotion embedding is the keys/values of an extra cross-attention, Eq. 5-6), "in_context"
        (an extra token before the frames)
    lambda_rec: weight of L_rec in Eq. 11; the paper does not give it, 1.0 weighs the terms equally
    prediction: what the network outputs: "eps" (the paper), or "x0" or "v" (ours, for small models: an
        eps network must match the noise in x_t to the last digit for x0 to come out smooth, which a
        tiny one trained for minutes does not; see docs/models.md). L_mse is on that target.
    drop_emotion: training probability of replacing the emotion by its null embedding (for CFG)
    velocity_weight, acceleration_weight: weights of the velocity and acceleration losses on x0_hat
        (``geometric_loss.py``; ours, not the paper's); 0 turns them off
    drop_speaker: training probability of replacing the speaker by its null embedding: generation for
        an unknown speaker uses that row, which would otherwise never be trained (ours; the paper
        samples with a known speaker)
    """

    clip_frames: int = 34
    joint_dim: int = 64
    joint_layers: int = 4
    temporal_dim: int = 512
    temporal_layers: int = 4
    layers: int = 8
    heads: int = 8
    audio_dim: int = 128
    audio_window: int | None = None
    ff_mult: int = 4
    dropout: float = 0.1
    emotion_integration: Literal["adaln", "cross_attention", "in_context"] = "adaln"
    lambda_rec: float = 1.0
    prediction: Literal["eps", "x0", "v"] = "eps"
    drop_emotion: float = 0.1
    velocity_weight: float = 0.0
    acceleration_weight: float = 0.0
    drop_speaker: float = 0.1

    def __post_init__(self) -> None:
        if self.emotion_integration not in EMOTION_INTEGRATIONS:
            raise ConfigError(
                f"emotion_integration must be one of {', '.join(EMOTION_INTEGRATIONS)}, "
                f"not {self.emotion_integration!r}"
            )
        for name in ("clip_frames", "joint_dim", "temporal_dim", "layers", "heads", "audio_dim", "ff_mult"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be a positive integer, got {getattr(self, name)}")
        for name in ("joint_dim", "temporal_dim"):
            if getattr(self, name) % self.heads:
                raise ConfigError(f"{name} {getattr(self, name)} must split into {self.heads} heads")
        for name in ("dropout", "drop_emotion", "drop_speaker"):
            if not 0 <= getattr(self, name) <= 1:
                raise ConfigError(f"{name} must be a probability in [0, 1], got {getattr(self, name)}")
        if self.prediction not in PREDICTIONS:
            raise ConfigError(f"prediction must be one of {', '.join(PREDICTIONS)}, not {self.prediction!r}")
        if self.audio_window is not None and self.audio_window < 0:
            raise ConfigError(f"audio_window must be None or >= 0 frames, got {self.audio_window}")
        if self.lambda_rec < 0:
            raise ConfigError(f"lambda_rec must not be negative, got {self.lambda_rec}")


def transformer_encoder(dim: int, layers: int, heads: int, ff_mult: int, dropout: float) -> nn.Module:
    """A pre-norm Transformer encoder (GELU) with a final LayerNorm, batch first."""
    layer = nn.TransformerEncoderLayer(
        dim, heads, ff_mult * dim, dropout, activation="gelu", batch_first=True, norm_first=True
    )
    return nn.TransformerEncoder(layer, layers, norm=nn.LayerNorm(dim), enable_nested_tensor=False)


class JointAwareTransformer(nn.Module):
    """(B, N, J, C) -> (B, D): the correlation token's output over J joint tokens (Sec. 3.4)."""

    def __init__(self, clip_frames: int, channels: int, dim: int, layers: int, heads: int, ff_mult: int,
                 dropout: float):
        super().__init__()
        self.collapse_time = nn.Linear(clip_frames, 1)  # the paper's linear map in R^{N x 1}
        self.embed = nn.Linear(channels, dim)
        self.correlation_token = nn.Parameter(0.02 * torch.randn(1, 1, dim))
        self.encoder = transformer_encoder(dim, layers, heads, ff_mult, dropout)

    def forward(self, x: Tensor) -> Tensor:
        joints = self.collapse_time(x.permute(0, 2, 3, 1)).squeeze(-1)  # (B, J, C)
        token = self.correlation_token.expand(x.shape[0], -1, -1)  # (B, 1, D)
        tokens = torch.cat([token, self.embed(joints)], dim=1)  # (B, 1 + J, D)
        positions = torch.arange(tokens.shape[1], device=x.device)
        return self.encoder(tokens + sinusoidal(positions, tokens.shape[-1]).to(tokens.dtype))[:, 0]


class TemporalAwareTransformer(nn.Module):
    """(B, N, J, C) -> (B, N, D): frames as tokens with learnable positions (Sec. 3.4, supplement)."""

    def __init__(self, clip_frames: int, features: int, dim: int, layers: int, heads: int, ff_mult: int,
                 dropout: float):
        super().__init__()
        self.embed = nn.Linear(features, dim)
        self.positions = nn.Parameter(0.02 * torch.randn(clip_frames, dim))
        self.encoder = transformer_encoder(dim, layers, heads, ff_mult, dropout)

    def forward(self, x: Tensor, padding: Tensor) -> Tensor:  # (B, N, J, C), (B, N) True where invalid
        frames = self.embed(x.flatten(2)) + self.positions[: x.shape[1]]
        return self.encoder(frames, src_key_padding_mask=padding if padding.any() else None)


class EMoG(nn.Module):
    """The EMoG denoiser: ``forward(x_t (B, N, J, C), t (B,), cond) -> eps_hat (B, N, J, C)``, N <=
    ``config.clip_frames`` (x0_hat or v_hat with ``config.prediction``).

    ``audio_dim`` is the width of the incoming per-frame speech features (the paper: wav2vec 2.0).
    ``text_dim`` is taken for the shared constructor signature; EMoG reads no transcript. An emotion id
    of -1 means "unknown": the classifier's prediction from the audio is used, so the emotion heard in
    the speech is the default and a given emotion transfers it (Sec. 4.5). The null emotion (for
    classifier-free guidance) comes only from ``cond.drop_emotion``.
    """

    seed_gesture: ClassVar[bool] = False  # seed poses are inpainted at sampling time, not a condition
    # bfloat16 on a CPU with AMX, the trunk's weights held in bfloat16 (``models.precision``): 2x
    # faster than float32 in batches of 4 to 16, and faster than autocast (benchmarks/bench_batching.py)
    cpu_bf16_gain: ClassVar[bool] = True
    # the bulk of the computation, which a bfloat16 copy holds in bfloat16; the embeddings, the emotion
    # classifier (its argmax) and the output head stay float32, and ``forward`` casts at the boundary
    bfloat16_trunk: ClassVar[tuple[str, ...]] = ("joints", "correlation", "frames", "fusion")

    def __init__(
        self,
        config: EMoGConfig,
        num_joints: int,
        channels: int,
        audio_dim: int,
        text_dim: int,
        num_emotions: int,
        num_speakers: int,
    ):
        super().__init__()
        if num_emotions < 1:
            raise ConfigError(f"EMoG needs at least one emotion label to classify, got {num_emotions}")
        self.config = config
        self.num_joints, self.channels = num_joints, channels
        width = config.temporal_dim

        self.joints = JointAwareTransformer(
            config.clip_frames, channels, config.joint_dim, config.joint_layers, config.heads,
            config.ff_mult, config.dropout,
        )
        self.correlation = nn.Linear(config.joint_dim, width)
        self.frames = TemporalAwareTransformer(
            config.clip_frames, num_joints * channels, width, config.temporal_layers, config.heads,
            config.ff_mult, config.dropout,
        )

        self.audio = nn.Linear(audio_dim, config.audio_dim)
        self.classifier = nn.Linear(config.audio_dim, num_emotions)
        self.timestep = TimestepEmbedding(width)
        self.speaker = LabelEmbedding(num_speakers, width)
        self.emotion = LabelEmbedding(num_emotions, width)

        context_dims = [config.audio_dim] + [width] * (config.emotion_integration == "cross_attention")
        self.fusion = nn.ModuleList(
            AdaLNFusionBlock(width, width, config.heads, config.ff_mult, config.dropout, context_dims)
            for _ in range(config.layers)
        )
        self.final_norm = AdaLN(width, width)
        self.decode = nn.Linear(width, num_joints * channels)

    @property
    def prediction(self) -> Literal["eps", "x0", "v"]:
        return self.config.prediction

    def forward(self, x_t: Tensor, t: Tensor, cond: Conditioning) -> Tensor:
        frames = self.check_shapes(x_t, cond)
        x, audio, valid = self.padded(x_t, cond)  # (B, N', J, C), (B, N', Da), (B, N')
        padding = ~valid
        x = x * valid[..., None, None]
        speech = self.audio(audio)  # (B, N', Da')

        emotion_ids = self.resolved_emotion(cond.emotion, speech, valid)
        emotion = self.emotion(emotion_ids, cond.drop_emotion)  # (B, W)
        context = self.timestep(t) + self.speaker(cond.speaker)  # (B, W): the AdaLN condition
        if self.config.emotion_integration == "adaln":
            context = context + emotion
        trunk = self.frames.embed.weight.dtype  # bfloat16 in a copy made for fast sampling
        x, context, emotion, speech = (value.to(trunk) for value in (x, context, emotion, speech))
        h = self.frames(x, padding) + self.correlation(self.joints(x))[:, None]  # (B, N', W)
        h = self.fused(h, context, emotion, self.timed(speech), padding)
        output = full_precision(self.output_head, h, context)  # (B, N', J*C), float32 under autocast
        return output.reshape(*x.shape)[:, :frames]

    def output_head(self, h: Tensor, context: Tensor) -> Tensor:
        """The final AdaLN and the linear map to the joint channels: (B, N, W), (B, W) -> (B, N, J*C)."""
        return self.decode(self.final_norm(h, context))

    @staticmethod
    def timed(speech: Tensor) -> Tensor:
        """The audio (B, N, Da') with sinusoidal frame positions: without them the cross-attention keys
        say what is heard but not when, and a frame could not find the speech at its own time."""
        positions = torch.arange(speech.shape[1], device=speech.device)
        return speech + sinusoidal(positions, speech.shape[-1]).to(speech.dtype)

    def fused(self, h: Tensor, context: Tensor, emotion: Tensor, speech: Tensor, padding: Tensor) -> Tensor:
        """The L fusion layers over the frames h (B, N', W), each reading the audio by cross-attention.
        Besides the AdaLN condition (in ``context`` already for "adaln", Eq. 3-4), the emotion can be
        the keys and values of a second cross-attention (Eq. 5-6) or a token before the frames."""
        integration = self.config.emotion_integration
        leading = int(integration == "in_context")
        audio_hidden = hidden_audio(padding, self.config.audio_window, leading)
        contexts, hidden_keys = [speech], [audio_hidden]
        if integration == "cross_attention":
            contexts, hidden_keys = [speech, emotion[:, None]], [audio_hidden, None]
        if integration == "in_context":
            h = torch.cat([emotion[:, None], h], dim=1)  # (B, 1 + N', W)
            padding = functional.pad(padding, (1, 0), value=False)
        for block in self.fusion:
            h = block(h, context, contexts, padding, hidden_keys)
        return h[:, 1:] if integration == "in_context" else h

    def predict_emotion(self, audio: Tensor, frame_mask: Tensor | None = None) -> Tensor:
        """Emotion logits (B, E) from speech features (B, N, Da), pooled over the frames that count."""
        return self.classify(self.audio(audio), valid_frames(frame_mask, audio))

    def classify(self, speech: Tensor, valid: Tensor) -> Tensor:
        """Sec. 3.3: mean-pool the projected audio (B, N, Da') over the valid frames, then phi -> (B, E)."""
        weights = valid.to(speech.dtype)[..., None]  # (B, N, 1)
        pooled = (speech * weights).sum(1) / weights.sum(1).clamp(min=1)
        return self.classifier(pooled)

    def resolved_emotion(self, emotion: Tensor, speech: Tensor, valid: Tensor) -> Tensor:
        """The given emotion ids, with the classifier's argmax where they are -1 (unknown)."""
        return torch.where(emotion < 0, self.classify(speech, valid).argmax(-1), emotion)

    def padded(self, x_t: Tensor, cond: Conditioning) -> tuple[Tensor, Tensor, Tensor]:
        """Motion, audio and the valid-frame mask, zero-padded (mask False) to ``clip_frames``."""
        missing = self.config.clip_frames - x_t.shape[1]
        return (
            functional.pad(x_t, (0, 0, 0, 0, 0, missing)),
            functional.pad(cond.audio, (0, 0, 0, missing)),
            functional.pad(valid_frames(cond.frame_mask, x_t), (0, missing), value=False),
        )

    def check_shapes(self, x_t: Tensor, cond: Conditioning) -> int:
        """The number of frames N, after checking that the clip and its condition fit the model."""
        if x_t.ndim != 4 or tuple(x_t.shape[2:]) != (self.num_joints, self.channels):
            raise ValueError(
                f"x_t must be (B, N, {self.num_joints}, {self.channels}), got {tuple(x_t.shape)}"
            )
        batch, frames = x_t.shape[:2]
        if frames > self.config.clip_frames:
            raise ValueError(
                f"EMoG takes clips of at most clip_frames = {self.config.clip_frames} frames, got {frames}"
            )
        if tuple(cond.audio.shape[:2]) != (batch, frames):
            raise ValueError(f"audio must be ({batch}, {frames}, Da) like x_t, got {tuple(cond.audio.shape)}")
        if cond.frame_mask is not None and not cond.frame_mask.any(dim=1).all():
            raise ValueError("every sample needs at least one valid frame in frame_mask")
        return frames

    def training_loss(
        self, x0: Tensor, cond: Conditioning, schedule: Schedule, generator: torch.Generator | None = None
    ) -> dict[str, Tensor]:
        """``L = L_mse + lambda_rec * L_rec + L_ce`` (Eq. 11) on one batch x0 (B, N, J, C).

        L_mse: mean squared error of the predicted noise (Eq. 9), per valid frame; of the predicted x0 or
            v with ``config.prediction`` "x0" or "v".
        L_rec: x0_hat from the predicted noise (Eq. 7), or from the x0 or v predicted; per valid frame
            the Euclidean norm of the error over all joint channels, averaged (Eq. 8). Eq. 7 multiplies
            eps errors by sqrt((1 - abar) / abar): about 160 at the last step of the linear schedule,
            20 000 for the cosine one, so eps EMoG belongs on the linear schedule of DDPM, as in the paper.
        L_ce: cross-entropy of the classifier against the emotion labels (Eq. 10), on the samples whose
            label is known. The emotion is dropped to its null embedding with ``config.drop_emotion``
            (on top of ``cond.drop_emotion``); the classifier still learns from those samples. The
            speaker is dropped to its null (id -1) with ``config.drop_speaker``.
        """
        batch, device = x0.shape[0], x0.device
        t = sample_timesteps(batch, schedule.num_steps, generator, device)
        noise = torch.randn(x0.shape, generator=generator, device=device, dtype=x0.dtype)
        x_t = q_sample(schedule, x0, t, noise)
        drop = bernoulli_drop(batch, self.config.drop_emotion, device, generator)
        if cond.drop_emotion is not None:
            drop = drop | cond.drop_emotion
        no_speaker = bernoulli_drop(batch, self.config.drop_speaker, device, generator)
        speaker = torch.where(no_speaker, -1, cond.speaker)
        dropped = replace(cond, drop_emotion=drop, speaker=speaker)
        output = self(x_t, schedule.timesteps.to(device)[t], dropped)

        weights = valid_frames(cond.frame_mask, x0).to(x0.dtype)  # (B, N)
        target = training_target(self.prediction, x0, noise, t, schedule)
        mse = masked_mean(((output - target) ** 2).mean(dim=(2, 3)), weights)
        x0_hat = predict_x0(self.prediction, output, x_t, t, schedule)
        rec = masked_mean(torch.linalg.vector_norm((x0_hat - x0).flatten(2), dim=-1), weights)
        ce = known_label_cross_entropy(self.predict_emotion(cond.audio, cond.frame_mask), cond.emotion)
        geometric = geometric_loss(x0_hat, x0, cond.frame_mask, self.config.velocity_weight,
                                   self.config.acceleration_weight)
        loss = mse + self.config.lambda_rec * rec + ce + geometric
        return {"loss": loss, "mse": mse.detach(), "rec": rec.detach(), "ce": ce.detach(),
                "geometric": geometric.detach()}


def hidden_audio(padding: Tensor, window: int | None, leading: int) -> Tensor:
    """The audio keys hidden from each query of the fusion layers: the padded frames (B, N), and with a
    ``window`` also the audio farther than ``window`` frames from the query's own frame, (B, leading + N,
    N). The ``leading`` tokens before the frames (the in-context emotion) and padded frames see all the
    valid audio, so no query is left without a key."""
    if window is None:
        return padding
    frames = torch.arange(padding.shape[1], device=padding.device)
    far = (frames[:, None] - frames[None, :]).abs() > window  # (N, N)
    far = functional.pad(far, (0, 0, leading, 0), value=False)  # (leading + N, N)
    valid_queries = functional.pad(~padding, (leading, 0), value=False)  # (B, leading + N)
    return padding[:, None, :] | (far[None] & valid_queries[:, :, None])


def valid_frames(frame_mask: Tensor | None, like: Tensor) -> Tensor:
    """(B, N) bool, True on the frames that count: ``frame_mask``, or every frame of ``like`` (B, N, ...)."""
    if frame_mask is None:
        return torch.ones(like.shape[:2], dtype=torch.bool, device=like.device)
    return frame_mask


def masked_mean(values: Tensor, weights: Tensor) -> Tensor:
    """Mean of per-frame values (B, N) over the weighted frames."""
    return (values * weights).sum() / weights.sum().clamp(min=1)


def known_label_cross_entropy(logits: Tensor, labels: Tensor) -> Tensor:
    """Mean cross-entropy over the samples with a label (>= 0); 0 when there are none. The unlabelled
    samples stay in the graph with weight 0, so every parameter gets a gradient (as DDP requires)."""
    known = labels >= 0
    losses = functional.cross_entropy(logits, labels.clamp(min=0), reduction="none")  # (B,)
    return (losses * known).sum() / known.sum().clamp(min=1)
