"""``ohgesture render MOTION.bvh [--audio WAV] [--caption TEXT] --out OUT.mp4``: an MP4 of a motion."""

from __future__ import annotations

import argparse
from pathlib import Path

from ohgesture.cli.outputs import claim_outputs


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "render",
        help="render a BVH motion to an MP4 video, with its speech",
        description="Render a BVH motion to an H.264 MP4 (skeleton seen from the front at a slight "
        "three-quarter angle), with the speech muxed in as AAC and cut or padded to the motion.",
    )
    parser.add_argument("motion", type=Path, metavar="MOTION.bvh", help="the motion to render")
    parser.add_argument("--audio", type=Path, metavar="WAV", help="speech to mux in (any rate or width)")
    parser.add_argument("--caption", metavar="TEXT", help="text in the top-left corner, e.g. the emotion")
    parser.add_argument("--out", type=Path, required=True, metavar="OUT.mp4", help="the video to write")
    parser.add_argument("--style", choices=["body", "sticks"], default="body",
                        help="draw the mannequin body (default) or the bones as sticks")
    parser.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ohgesture.motion import read_bvh
    from ohgesture.render import render_video

    claim_outputs({"--out": args.out}, args.force, inputs={"MOTION.bvh": args.motion, "--audio": args.audio})
    motion = read_bvh(args.motion)
    render_video(motion, args.out, audio=args.audio, caption=args.caption, progress=True,
                 style=args.style)
    print(f"{motion.num_frames} frames ({motion.duration:.2f} s) -> {args.out}")
    return 0
