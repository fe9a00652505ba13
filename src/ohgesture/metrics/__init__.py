"""Evaluation metrics of co-speech gesture generation, as BEAT and the EMoG paper define them: FGD (with
its trainable motion encoder), BeatAlign, SRGR, L1 diversity, emotion recognisability; the plots; and
the baselines every report shows beside a model; and the GENEA challenge's smoothness measures (mean
acceleration and jerk of joint positions). Each function's docstring gives the definition and
where it departs from BEAT's public code, and why."""

from ohgesture.metrics.baselines import baselines, mean_pose_baseline, noise_baseline, random_clip_baseline
from ohgesture.metrics.beat_align import (
    BEAT2_UPPER_BODY_13,
    audio_beats,
    beat_align,
    beat_align_beat2,
    joint_speeds,
    mean_speed,
    motion_beats,
    onset_envelope,
    speed_onset_correlation,
)
from ohgesture.metrics.bootstrap import (
    RealGaussian,
    UnitMoments,
    change_interval,
    paired_change_interval,
    resampled_distances,
)
from ohgesture.metrics.diversity import l1_diversity, sample_diversity
from ohgesture.metrics.emotion import (
    EmotionProbe,
    evaluate_probe,
    load_emotion_probe,
    train_emotion_probe,
    window_statistics,
)
from ohgesture.metrics.errors import MetricError
from ohgesture.metrics.fgd import (
    MotionEncoder,
    autoencoder_loss,
    fgd,
    load_motion_encoder,
    raw_fgd,
    train_motion_encoder,
    windows_of,
)
from ohgesture.metrics.frechet import frechet_distance
from ohgesture.metrics.plots import plot_beat_alignment, plot_speed_and_onsets, plot_speed_profiles, plot_tsne
from ohgesture.metrics.smoothness import (
    acceleration_per_joint,
    jerk_per_joint,
    joint_derivative,
    mean_acceleration,
    mean_jerk,
    smoothness_ratio,
    smoothness_scores,
)
from ohgesture.metrics.srgr import srgr

__all__ = [
    "BEAT2_UPPER_BODY_13",
    "EmotionProbe",
    "MetricError",
    "MotionEncoder",
    "RealGaussian",
    "UnitMoments",
    "acceleration_per_joint",
    "audio_beats",
    "autoencoder_loss",
    "baselines",
    "beat_align",
    "beat_align_beat2",
    "change_interval",
    "evaluate_probe",
    "fgd",
    "frechet_distance",
    "jerk_per_joint",
    "joint_derivative",
    "joint_speeds",
    "l1_diversity",
    "load_emotion_probe",
    "load_motion_encoder",
    "mean_acceleration",
    "mean_jerk",
    "mean_pose_baseline",
    "mean_speed",
    "motion_beats",
    "noise_baseline",
    "onset_envelope",
    "paired_change_interval",
    "plot_beat_alignment",
    "plot_speed_and_onsets",
    "plot_speed_profiles",
    "plot_tsne",
    "random_clip_baseline",
    "raw_fgd",
    "resampled_distances",
    "sample_diversity",
    "smoothness_ratio",
    "smoothness_scores",
    "speed_onset_correlation",
    "srgr",
    "train_emotion_probe",
    "train_motion_encoder",
    "window_statistics",
    "windows_of",
]
