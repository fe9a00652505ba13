"""The configuration tree of a training run (``configs/*.yaml`` fill it; any key can be overridden)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from ohgesture.errors import ConfigError
from ohgesture.models.emog import EMoGConfig
from ohgesture.models.ohgesture import OHGestureConfig


@dataclass(frozen=True)
class ModelSection:
    """Which denoiser, and the settings of each family (only the chosen one is used)."""

    name: Literal["ohgesture", "emog"] = "ohgesture"
    ohgesture: OHGestureConfig = field(default_factory=OHGestureConfig)
    emog: EMoGConfig = field(default_factory=EMoGConfig)

    @property
    def family(self) -> OHGestureConfig | EMoGConfig:
        return getattr(self, self.name)


@dataclass(frozen=True)
class DataSection:
    """Training windows: clip length and stride, EMoG's variable-length strategy, which features."""

    clip_frames: int = 88
    stride: int = 10
    variable_length: bool = False
    min_fraction: float = 0.3
    audio_features: tuple[str, ...] = ("acoustic", "speech")
    text: bool = True
    num_workers: int = 0
    # Ours (both papers train on whole windows): the share of windows whose audio is hidden after a
    # random frame, as a look-ahead stream hides the audio not yet spoken (see docs/streaming.md).
    audio_lookahead: float = 0.0


@dataclass(frozen=True)
class DiffusionSection:
    schedule: Literal["cosine", "linear"] = "cosine"
    steps: int = 1000


@dataclass(frozen=True)
class TrainSection:
    """Optimisation. ``batch_size`` is the global batch; ``micro_batch`` the samples per forward pass
    (0: the global batch split evenly over the processes); chunks beyond one per process are
    accumulated. Randomness is keyed by (seed, step, chunk), so a run's result does not depend on how
    many processes share it."""

    steps: int = 100000
    batch_size: int = 64
    micro_batch: int = 0
    lr: float = 3e-5
    weight_decay: float = 0.01
    warmup_steps: int = 1000
    min_lr_ratio: float = 0.1
    grad_clip: float = 1.0
    ema_decay: float = 0.9999
    checkpoint_every: int = 5000
    log_every: int = 50
    seed: int = 0
    bf16: bool = True


@dataclass(frozen=True)
class TrainConfig:
    model: ModelSection = field(default_factory=ModelSection)
    data: DataSection = field(default_factory=DataSection)
    diffusion: DiffusionSection = field(default_factory=DiffusionSection)
    train: TrainSection = field(default_factory=TrainSection)

    def __post_init__(self) -> None:
        if self.model.name == "emog" and self.data.clip_frames > self.model.emog.clip_frames:
            raise ConfigError(f"data.clip_frames ({self.data.clip_frames}) exceeds model.emog.clip_frames "
                              f"({self.model.emog.clip_frames}): the joint-aware Transformer is fixed")
        if not 0.0 <= self.data.audio_lookahead <= 1.0:
            raise ConfigError(f"data.audio_lookahead is a share of the windows, between 0 and 1; "
                              f"got {self.data.audio_lookahead}")
        for key in ("steps", "batch_size", "checkpoint_every", "log_every"):
            if getattr(self.train, key) < 1:
                raise ConfigError(f"train.{key} must be at least 1, not {getattr(self.train, key)}")
        if not self.train.lr > 0:
            raise ConfigError(f"train.lr must be more than 0, not {self.train.lr}")
        if self.train.micro_batch and self.train.batch_size % self.train.micro_batch:
            raise ConfigError(f"train.batch_size ({self.train.batch_size}) must be a multiple of "
                              f"train.micro_batch ({self.train.micro_batch})")

    @property
    def seed_frames(self) -> int:
        """Seed frames the windows carry: OHGesture's seed gesture; EMoG seeds by inpainting instead."""
        return self.model.ohgesture.seed_frames if self.model.name == "ohgesture" else 0
