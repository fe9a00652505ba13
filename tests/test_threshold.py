"""Dynamic thresholding of the x0 estimate (Saharia et al. 2022), alone and inside the sampler."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ohgesture.conditioning import Conditioning
from ohgesture.diffusion import make_schedule
from ohgesture.diffusion.process import eps_to_x0, q_sample
from ohgesture.diffusion.threshold import DynamicThreshold, data_percentile
from ohgesture.models.emog import EMoGConfig
from ohgesture.models.registry import build_model
from ohgesture.sampling import sample_clip


def test_x0_within_the_bound_is_left_alone():
    x0 = torch.rand(3, 10, 4) * 4 - 2  # |x0| < 2
    torch.testing.assert_close(DynamicThreshold(0.995, 2.5)(x0), x0, rtol=0, atol=0)


def test_an_exploded_estimate_is_clipped_at_its_percentile_and_scaled_back_to_the_bound():
    """Imagen's rule by hand (numpy): per sample s = max(bound, quantile_p |x0|), then
    clip(x0, -s, s) * bound / s."""
    generator = torch.Generator().manual_seed(0)
    x0 = torch.randn(4, 34, 6, generator=generator) * torch.tensor([1.0, 10.0, 50.0, 0.1])[:, None, None]
    out = DynamicThreshold(0.99, 3.0)(x0).numpy()
    for sample, result in zip(x0.numpy(), out, strict=True):
        s = max(3.0, np.quantile(np.abs(sample), 0.99))
        np.testing.assert_allclose(result, np.clip(sample, -s, s) * 3.0 / s, rtol=1e-5, atol=1e-6)
    assert np.abs(out[2]).max() == pytest.approx(3.0, rel=1e-5)  # 50x the data -> back inside the bound
    assert np.corrcoef(out[1].ravel(), x0[1].numpy().ravel())[0, 1] > 0.98  # the shape is kept


def test_with_the_noise_level_the_exact_posterior_mean_passes_and_white_errors_shrink_to_its_scale():
    """Gaussian data of unit variance, whose posterior mean is known: E[x0 | x_t] = sqrt(abar) x_t.
    Given each step's alpha_bar, that mean is left (almost) alone at every noise level, while an eps
    estimate off by white noise of 0.05 (x0 off by 0.05 sqrt((1 - abar) / abar)) is scaled back to the
    mean's own size, sqrt(abar) times the data's, where Imagen's fixed bound leaves it at the data's."""
    generator = torch.Generator().manual_seed(0)
    schedule = make_schedule("linear", 1000)
    x0 = torch.randn(5, 34, 12, 6, generator=generator)
    noise = torch.randn(x0.shape, generator=generator)
    t = torch.tensor([0, 250, 500, 750, 999])
    abar = schedule.alphas_cumprod[t].float()
    x_t = q_sample(schedule, x0, t, noise)
    threshold = DynamicThreshold(0.995, data_percentile(x0))
    posterior_mean = abar.sqrt().view(-1, 1, 1, 1) * x_t
    kept = threshold(posterior_mean, abar)
    relative = (kept - posterior_mean).flatten(1).norm(dim=1) / posterior_mean.flatten(1).norm(dim=1)
    assert relative.max() < 0.1, relative  # a sample's own percentile strays a few % from the data's
    wrong = eps_to_x0(schedule, x_t, t, noise + 0.05 * torch.randn(x0.shape, generator=generator))
    rms = lambda values: values.flatten(1).pow(2).mean(1).sqrt()  # noqa: E731
    np.testing.assert_allclose(rms(threshold(wrong, abar))[2:], abar[2:].sqrt(), rtol=0.1)
    assert (rms(threshold(wrong))[3:] > 0.8).all()


def test_the_data_percentile_is_the_bound_of_data():
    values = torch.linspace(-4, 4, 8001)
    assert data_percentile(values, 0.5) == pytest.approx(2.0, abs=1e-3)
    with pytest.raises(ValueError, match="percentile"):
        DynamicThreshold(1.5, 1.0)


@pytest.mark.parametrize("prediction", ["eps", "x0", "v"])
def test_every_x0_estimate_of_the_sampler_is_thresholded(prediction):
    """Through sample_clip: the x0_hat the sampler steps with never exceeds the bound, whatever the
    model predicts; without the threshold an untrained eps model's estimates go far beyond it."""
    torch.manual_seed(0)
    config = EMoGConfig(clip_frames=12, joint_dim=16, joint_layers=1, temporal_dim=32, temporal_layers=1,
                        layers=1, heads=2, audio_dim=8, ff_mult=2, dropout=0.0, prediction=prediction)
    model = build_model("emog", config, num_joints=3, channels=6, audio_dim=5, text_dim=0, num_emotions=2,
                        num_speakers=1)
    with torch.no_grad():
        for parameter in model.parameters():
            parameter.add_(0.3 * torch.randn_like(parameter))
    cond = Conditioning(audio=torch.randn(2, 12, 5), emotion=torch.tensor([0, 1]),
                        speaker=torch.tensor([0, 0]))
    peaks = {}
    for threshold in (None, DynamicThreshold(0.995, 2.0)):
        seen: list[float] = []

        def record(i, n, x_t, x0_hat, seen=seen):
            seen.append(x0_hat.abs().max().item())

        out = sample_clip(model.eval(), cond, 12, make_schedule("linear", 1000), steps=10,
                          generator=torch.Generator().manual_seed(1), threshold=threshold, callback=record)
        peaks[threshold is not None] = max(seen)
        assert torch.isfinite(out).all()
    assert peaks[True] <= 2.0 * (1 + 1e-4)
    if prediction == "eps":
        assert peaks[False] > 10.0
