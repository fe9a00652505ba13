"""Into the user's engine: glTF 2.0 (GLB) with a mannequin body, FBX through Blender, retargeting.

This room sits above the pipeline and uses ``motion/``; nothing below imports it.
"""

from ohgesture.export.gltf_reader import read_gltf
from ohgesture.export.gltf_writer import write_gltf
from ohgesture.export.units import metres_per_unit

__all__ = ["metres_per_unit", "read_gltf", "write_gltf"]
