"""The diffusion core: schedules, the forward process, samplers and guidance. Imports torch only;
nothing here knows about joints, audio or emotions."""

from ohgesture.diffusion.guidance import (
    Known,
    ModelFn,
    cfg,
    cfg_batched,
    impose_known,
    interpolate,
    paste_known,
)
from ohgesture.diffusion.process import (
    PREDICTIONS,
    Prediction,
    eps_to_x0,
    posterior_mean,
    predict_eps,
    predict_x0,
    q_sample,
    sample_timesteps,
    training_target,
    v_target,
    v_to_eps,
    v_to_x0,
    x0_to_eps,
)
from ohgesture.diffusion.samplers import SAMPLERS, Callback, ddim_sample, ddpm_sample, dpmpp_sample, sample
from ohgesture.diffusion.schedule import Schedule, cosine_betas, linear_betas, make_schedule, respace

__all__ = [
    "PREDICTIONS",
    "SAMPLERS",
    "Callback",
    "Known",
    "ModelFn",
    "Prediction",
    "Schedule",
    "cfg",
    "cfg_batched",
    "cosine_betas",
    "ddim_sample",
    "ddpm_sample",
    "dpmpp_sample",
    "eps_to_x0",
    "impose_known",
    "interpolate",
    "linear_betas",
    "make_schedule",
    "paste_known",
    "posterior_mean",
    "predict_eps",
    "predict_x0",
    "q_sample",
    "respace",
    "sample",
    "sample_timesteps",
    "training_target",
    "v_target",
    "v_to_eps",
    "v_to_x0",
    "x0_to_eps",
]
