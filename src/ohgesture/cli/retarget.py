"""``ohgesture retarget MOTION --to mixamo|vrm|smplx|beat|zeggs|RIG --out OUT.bvh|OUT.glb``."""

from __future__ import annotations

import argparse
from pathlib import Path

from ohgesture.cli.outputs import claim_outputs


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "retarget", help="move a motion onto another rig (Mixamo, VRM, SMPL-X, or your own)",
        description="Retarget a motion onto a rig: a preset (mixamo, vrm, smplx, beat, zeggs) or your own "
                    "rig file (BVH, GLB/glTF). Joints are matched by name; each mapped joint follows the "
                    "source's bone directions, corrected for the two rest poses.")
    parser.add_argument("motion", type=Path, metavar="MOTION", help="the motion (.bvh, .glb, .gltf, .npz)")
    parser.add_argument("--to", required=True, metavar="PRESET|RIG", help="preset name or rig file")
    parser.add_argument("--out", type=Path, required=True, metavar="OUT.bvh|OUT.glb|OUT.fbx")
    parser.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ohgesture.export.formats import check_output, read_motion, write_motion
    from ohgesture.export.retarget import load_rig, retarget

    check_output(args.out)
    claim_outputs({"--out": args.out}, args.force, inputs={"MOTION": args.motion, "--to": Path(args.to)})
    rig = load_rig(args.to)
    motion = read_motion(args.motion)
    moved = retarget(motion, rig, report=print)
    write_motion(moved, args.out)
    print(f"{moved.num_frames} frames on {rig.name} ({moved.skeleton.num_joints} joints) -> {args.out}")
    return 0
