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
PRECISIONS = ("auto", "float32", "bfloat16")
DEFAULT_PRECISION = "auto"
