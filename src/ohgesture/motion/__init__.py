"""Motion geometry: skeletons, BVH files, rotations, kinematics, resampling and model features.

Nothing here knows about learning. The names below are imported on first use, so that reading a BVH
file does not load torch (which only the kinematics and the tensor rotations need).
"""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach(
    __name__,
    submod_attrs={
        "bvh": ["read_bvh", "write_bvh"],
        "mirror": ["mirror_motion"],
        "motion": ["Motion"],
        "representation": ["Representation", "decode", "encode"],
        "resample": ["resample"],
        "skeleton": ["Skeleton"],
        "smplx": ["read_smplx_npz"],
        "subsets": ["expand_motion", "resolve_joints", "subset_motion"],
    },
)
