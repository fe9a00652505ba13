"""``ohgesture export MOTION --out OUT.glb|OUT.fbx [--units cm|m] [--no-mesh]``: into the user's engine."""

from __future__ import annotations

import argparse
from pathlib import Path

from ohgesture.cli.outputs import claim_outputs


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "export", help="write a motion as glTF (GLB) or FBX, with a mannequin body",
        description="Write a motion (BVH, GLB/glTF or SMPL-X .npz) as binary glTF 2.0 or as FBX (through "
                    "Blender: pip install 'ohgesture[blender]'): the skeleton, its animation in metres, "
                    "and a skinned mannequin so any viewer shows a body.")
    parser.add_argument("motion", type=Path, metavar="MOTION", help="the motion (.bvh, .glb, .gltf, .npz)")
    parser.add_argument("--out", type=Path, required=True, metavar="OUT.glb|OUT.fbx", help="file to write")
    parser.add_argument("--units", choices=["cm", "m"],
                        help="the motion file's unit (default: told from the skeleton's size)")
    parser.add_argument("--no-mesh", dest="mesh", action="store_false", help="the skeleton only, no body")
    parser.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ohgesture.export.formats import check_output, read_motion, write_motion

    check_output(args.out, {".glb": "binary glTF 2.0", ".fbx": "FBX, through Blender"})
    claim_outputs({"--out": args.out}, args.force, inputs={"MOTION": args.motion})
    motion = read_motion(args.motion)
    write_motion(motion, args.out, units=args.units, mesh=args.mesh)
    size = args.out.stat().st_size / 1e6
    print(f"{motion.num_frames} frames ({motion.duration:.2f} s), {size:.1f} MB -> {args.out}")
    return 0
