"""The choices a generation request offers and their defaults, in a module that imports nothing.

The command line builds its parser from them before torch is imported, so that ``generate`` can start
the speech features in another process while torch loads (:mod:`ohgesture.features.prefetch`).
"""

SAMPLERS = ("ddpm", "ddim", "dpmpp")  # the names of ohgesture.diffusion.SAMPLERS (a test checks them)
# docs/PERFORMANCE.md has the quality table that chose these
DEFAULT_SAMPLER = "ddim"
DEFAULT_STEPS = 25
SCHEDULES = ("parallel", "sequential")
DEFAULT_SCHEDULE = "parallel"
SPACINGS = ("auto", "sqrt", "linear")  # which trained steps a sampler visits (diffusion.schedule.kept_steps)
DEFAULT_SPACING = "auto"
PRECISIONS = ("auto", "float32", "bfloat16")
DEFAULT_PRECISION = "auto"


def spacing_for(spacing: str, prediction: str) -> str:
    """The spacing ``spacing`` stands for with a network that predicts ``prediction``: "auto" is sqrt
    for x0 networks and linear for eps and v ones. Sqrt's last jump is long (from t = 204 of 1000 at 25
    steps), so the output is nearly the x0 estimate of that step; an eps network's x0 estimate carries
    its error times sqrt((1 - abar_t) / abar_t), which is still large there."""
    if spacing != "auto":
        return spacing
    return "sqrt" if prediction == "x0" else "linear"
