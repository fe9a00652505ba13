"""``ohgesture view MOTION.bvh [--audio WAV] --out OUT.html``: a self-contained offline viewer page."""

from __future__ import annotations

import argparse
from pathlib import Path

from ohgesture.cli.outputs import claim_outputs


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "view",
        help="write an offline web page that plays a BVH motion with its speech",
        description="Write one self-contained HTML file that plays a BVH motion in any browser, offline: "
        "orbit, zoom, play/pause, a scrubber, and the speech in sync.",
    )
    parser.add_argument("motion", type=Path, metavar="MOTION.bvh", help="the motion to show")
    parser.add_argument("--audio", type=Path, metavar="WAV", help="speech to embed (any rate or width)")
    parser.add_argument("--title", metavar="TEXT", help="page title (default: the motion's file name)")
    parser.add_argument("--out", type=Path, required=True, metavar="OUT.html", help="the page to write")
    parser.add_argument("--style", choices=["body", "sticks"], default="body",
                        help="draw the mannequin body (default) or the bones as sticks")
    parser.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ohgesture.motion import read_bvh
    from ohgesture.render import build_viewer

    claim_outputs({"--out": args.out}, args.force, inputs={"MOTION.bvh": args.motion, "--audio": args.audio})
    motion = read_bvh(args.motion)
    build_viewer(motion, args.out, audio=args.audio, title=args.title or args.motion.name,
                 style=args.style)
    size = args.out.stat().st_size / 1e6
    print(f"{motion.num_frames} frames ({motion.duration:.2f} s), {size:.1f} MB -> {args.out}")
    return 0
