"""``ohgesture synthesize``: write a procedural speech + gesture corpus with known structure."""

from __future__ import annotations

import argparse
from pathlib import Path

from ohgesture.cli.options import COUNT, NATURAL, POSITIVE, number
from ohgesture.cli.outputs import claim_outputs
from ohgesture.data.synthetic import DEFAULT_EMOTIONS, write_corpus
from ohgesture.errors import InputFileError
from ohgesture.progress import progress_bar


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "synthesize", help="write a synthetic paired speech + gesture corpus",
        description="Write a procedural corpus (BVH + WAV + transcripts + labels) whose gesture strokes "
                    "sit on the stressed syllables and whose emotion sets stroke size, rate and height.")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--takes", type=COUNT, default=8, help="number of takes (default 8)")
    parser.add_argument("--seconds", type=number(float, 1, above=True), default=20.0,
                        help="length of each take (default 20)")
    parser.add_argument("--seed", type=NATURAL, default=0, help="random seed (default 0)")
    parser.add_argument("--layout", choices=["folder", "beat"], default="folder",
                        help="folder: NAME.bvh/.wav/.json + labels.csv; beat: BEAT v0.2.1 naming and files")
    parser.add_argument("--fps", type=POSITIVE, default=None, help="motion frame rate (folder 30, beat 120)")
    parser.add_argument("--emotions", default=",".join(DEFAULT_EMOTIONS),
                        help="comma-separated BEAT emotion names (default: %(default)s)")
    parser.add_argument("--force", action="store_true", help="write into a folder that is not empty")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    out: Path = args.out
    claim_outputs({}, args.force, folders={"--out": out})
    if out.is_dir() and any(out.iterdir()) and not args.force:
        raise InputFileError(out, "folder is not empty (use --force to write into it)")
    emotions = tuple(name.strip() for name in args.emotions.split(",") if name.strip())
    with progress_bar(total=args.takes, desc="synthesize", unit="take") as bar:
        paths = write_corpus(out, takes=args.takes, seconds=args.seconds, seed=args.seed, layout=args.layout,
                             fps=args.fps, emotions=emotions, progress=lambda done, total: bar.update(1))
    print(f"wrote {len(paths)} takes to {out}")
    return 0
