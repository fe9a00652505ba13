"""Run inside a Blender Python process (``python -m ohgesture.export.blender_job GLB FBX FPS``): GLB -> FBX.

Blender's own glTF importer builds the armature, its action and the skinned mannequin from the GLB we
wrote; its FBX exporter writes them out with every frame baked. This module imports ``bpy`` and is only
ever started as a subprocess by :func:`ohgesture.export.fbx.write_fbx`, so Blender's process state
(its scene, its add-ons, its signal handlers) never touches the caller's.
"""

from __future__ import annotations

import sys
from fractions import Fraction

import bpy


def gltf_to_fbx(glb: str, fbx: str, fps: float) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    rate = Fraction(fps).limit_denominator(1001)
    scene.render.fps, scene.render.fps_base = rate.numerator, rate.numerator / fps
    bpy.ops.import_scene.gltf(filepath=glb, disable_bone_shape=True)
    armature = next(obj for obj in scene.objects if obj.type == "ARMATURE")
    action = armature.animation_data.action
    scene.frame_start, scene.frame_end = (round(frame) for frame in action.frame_range)
    bpy.ops.export_scene.fbx(filepath=fbx, use_selection=False, object_types={"ARMATURE", "MESH"},
                             add_leaf_bones=False, bake_anim=True, bake_anim_use_all_actions=False,
                             bake_anim_use_nla_strips=False, bake_anim_force_startend_keying=True,
                             bake_anim_simplify_factor=0.0, path_mode="STRIP")


if __name__ == "__main__":
    gltf_to_fbx(sys.argv[1], sys.argv[2], float(sys.argv[3]))
