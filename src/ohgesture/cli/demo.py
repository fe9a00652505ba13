"""``ohgesture demo``: the whole product end to end on synthetic data, offline, in a few minutes."""

from __future__ import annotations

import argparse
from pathlib import Path

from ohgesture.cli.options import COUNT
from ohgesture.cli.outputs import claim_outputs
from ohgesture.demo import run_demo, summary
from ohgesture.errors import InputFileError


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "demo", help="synthetic data -> train a tiny model -> generate -> render -> evaluate",
        description="Write a synthetic corpus, preprocess it, train a tiny OHGesture model, generate "
                    "gestures for held-out speech in two emotions, render an MP4 and a web viewer page, "
                    "and evaluate against the baselines. Leaves the checkpoint at OUT/checkpoint/.")
    parser.add_argument("--out", type=Path, default=Path("demo"), help="output folder (default: demo)")
    parser.add_argument("--steps", type=COUNT, help="training steps (default: the tiny config's)")
    parser.add_argument("--force", action="store_true", help="write into a folder that is not empty")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    claim_outputs({}, args.force, folders={"--out": args.out})
    if args.out.exists() and any(args.out.iterdir()) and not args.force:
        raise InputFileError(args.out, "folder is not empty (use --force to write into it)")
    print(summary(run_demo(args.out, steps=args.steps)))
    return 0
