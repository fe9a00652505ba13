"""Run by Blender's Python (``python tests/blender_read_fbx.py FBX OUT.json``): read an FBX back through
Blender's own FBX importer and dump its armature's joint world positions at every frame, and its meshes.

Blender is Z up; positions are written as Blender gives them (metres, X right, Y back, Z up).
"""

from __future__ import annotations

import json
import sys

import bpy


def read(fbx: str) -> dict:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.fbx(filepath=fbx, automatic_bone_orientation=False)
    scene = bpy.context.scene
    armature = next(obj for obj in scene.objects if obj.type == "ARMATURE")
    start, end = (round(f) for f in armature.animation_data.action.frame_range)
    frames = {}
    for frame in range(start, end + 1):
        scene.frame_set(frame)
        frames[frame] = {bone.name: list(armature.matrix_world @ bone.head) for bone in armature.pose.bones}
    meshes = [{"name": obj.name, "vertices": len(obj.data.vertices),
               "skinned_to": [m.object.name for m in obj.modifiers if m.type == "ARMATURE" and m.object]}
              for obj in scene.objects if obj.type == "MESH"]
    return {"fps": scene.render.fps / scene.render.fps_base, "start": start, "end": end, "frames": frames,
            "meshes": meshes}


if __name__ == "__main__":
    with open(sys.argv[2], "w") as out:
        json.dump(read(sys.argv[1]), out)
