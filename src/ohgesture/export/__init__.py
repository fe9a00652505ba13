"""Into the user's engine: glTF 2.0 (GLB) with a mannequin body, FBX through Blender, retargeting.

This room sits above the pipeline and uses ``motion/``; nothing below imports it. The names below are
imported on first use: the glTF writer brings trimesh and matplotlib (its mannequin), which a command
writing BVH through :mod:`ohgesture.export.formats` does not need.
"""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach(
    __name__,
    submod_attrs={
        "gltf_reader": ["read_gltf"],
        "gltf_writer": ["write_gltf"],
        "units": ["metres_per_unit"],
    },
)
