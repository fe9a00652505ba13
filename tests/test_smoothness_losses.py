"""The velocity and acceleration losses: values worked out by hand, masks, and their place in both
models' training losses."""

from __future__ import annotations

import torch

from ohgesture.conditioning import Conditioning
from ohgesture.diffusion import make_schedule
from ohgesture.models.emog import EMoG, EMoGConfig
from ohgesture.models.geometric_loss import geometric_loss
from ohgesture.models.ohgesture import OHGesture, OHGestureConfig


def clips(frames: int = 10) -> torch.Tensor:
    """A smooth batch (2, M, 3, 2): a straight line in time per channel."""
    t = torch.arange(frames, dtype=torch.float32)
    return (t[None, :, None, None] * torch.tensor([0.5, -1.0])).expand(2, frames, 3, 2).clone()


def test_a_constant_offset_costs_no_velocity_and_a_drift_no_acceleration():
    target = clips()
    offset = target + 3.0
    drift = target + 0.2 * torch.arange(10.0)[None, :, None, None]
    assert geometric_loss(offset, target, None, 1.0, 1.0) == 0
    assert geometric_loss(drift, target, None, 0.0, 1.0).abs() < 1e-10
    assert torch.isclose(geometric_loss(drift, target, None, 1.0, 0.0), torch.tensor(0.04))


def test_alternating_jitter_costs_4e2_in_velocity_and_16e2_in_acceleration():
    # x̂ = x ± e alternately: first differences ±2e, second differences ±4e
    target, e = clips(), 0.1
    jitter = target + e * torch.where(torch.arange(10) % 2 == 0, 1.0, -1.0)[None, :, None, None]
    assert torch.isclose(geometric_loss(jitter, target, None, 1.0, 0.0), torch.tensor(4 * e**2))
    assert torch.isclose(geometric_loss(jitter, target, None, 0.0, 1.0), torch.tensor(16 * e**2))
    assert torch.isclose(geometric_loss(jitter, target, None, 0.5, 2.0), torch.tensor((2 + 32) * e**2))


def test_differences_that_touch_a_masked_frame_do_not_count():
    target = clips()
    mask = torch.arange(10)[None].expand(2, 10) < 7  # frames 7, 8, 9 are padding
    changed = target.clone()
    changed[:, 7:] = 100.0
    assert geometric_loss(changed, target, mask, 1.0, 1.0) == 0
    assert geometric_loss(changed, target, None, 1.0, 1.0) > 100


def test_both_models_add_it_to_their_training_loss_with_the_config_weight():
    torch.manual_seed(0)
    generator = torch.Generator().manual_seed(1)
    x0 = torch.randn(2, 12, 3, 6, generator=generator)
    cond = Conditioning(audio=torch.randn(2, 12, 10, generator=generator), emotion=torch.tensor([0, 1]),
                        speaker=torch.zeros(2, dtype=torch.long))
    for velocity, acceleration in ((0.0, 0.0), (1.0, 2.0)):
        small = OHGestureConfig(latent=32, layers=1, heads=2, ff=64, window=5, emotion_dim=8, seed_dim=24,
                                audio_dim=8, text_dim=8, seed_frames=4, velocity_weight=velocity,
                                acceleration_weight=acceleration)
        model = OHGesture(small, 3, 6, 10, 0, 2, num_speakers=1)
        parts = model.training_loss(x0, cond, make_schedule("cosine", 1000), torch.Generator().manual_seed(0))
        assert (parts["geometric"] == 0) == (velocity == 0)
        torch.testing.assert_close(parts["loss"], parts["huber_x0"] + parts["geometric"])
        emog = EMoG(EMoGConfig(clip_frames=12, joint_dim=16, joint_layers=1, temporal_dim=32,
                               temporal_layers=1, layers=1, heads=2, audio_dim=8, ff_mult=2,
                               velocity_weight=velocity, acceleration_weight=acceleration), 3, 6, 10, 0, 2, 1)
        parts = emog.training_loss(x0, cond, make_schedule("linear", 1000), torch.Generator().manual_seed(0))
        assert (parts["geometric"] == 0) == (velocity == 0)
        total = parts["mse"] + emog.config.lambda_rec * parts["rec"] + parts["ce"] + parts["geometric"]
        torch.testing.assert_close(parts["loss"], total)
