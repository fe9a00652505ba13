"""ohgesture: emotive co-speech 3D gesture generation with diffusion models."""

import lazy_loader

from ohgesture.errors import OhgestureError

__version__ = "0.1.0"

# Imported on first use: the motion code brings torch and the pipeline the models, which neither
# ``ohgesture --help`` nor a plain motion script needs at start-up.
__getattr__, __dir__, _lazy = lazy_loader.attach(
    __name__,
    submod_attrs={
        "motion": ["Motion", "Skeleton", "read_bvh", "read_smplx_npz", "write_bvh"],
        "pipeline": ["GesturePipeline"],
    },
)
__all__ = ["OhgestureError", "__version__", *_lazy]
