"""``ohgesture evaluate``: score a checkpoint on a split of a cache, with the baselines beside it."""

from __future__ import annotations

import argparse
from pathlib import Path

from ohgesture.cli.options import COUNT, FINITE, NATURAL
from ohgesture.cli.outputs import claim_outputs, progress_bar
from ohgesture.evaluate import evaluate, markdown, write_report
from ohgesture.generation_options import DEFAULT_STEPS


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "evaluate", help="score a checkpoint on a cache split, with baselines",
        description="Generate for every take of a split and compute FGD (raw, and with --fgd-encoder), "
                    "BeatAlign, the speed-onset correlation, SRGR, L1 diversity and (with --emotion-probe) "
                    "emotion recognisability, for the model and for the ground truth, mean pose, a random "
                    "real clip and noise. Writes JSON and a Markdown table beside it.")
    parser.add_argument("--checkpoint", type=Path, required=True)
    parser.add_argument("--data", type=Path, required=True, help="feature cache")
    parser.add_argument("--split", default="test")
    parser.add_argument("--out", type=Path, required=True, help="report.json (report.md is written beside)")
    parser.add_argument("--fgd-encoder", type=Path, help="checkpoint from `ohgesture train-fgd`")
    parser.add_argument("--emotion-probe", type=Path, help="checkpoint from `ohgesture train-emotion-probe`")
    parser.add_argument("--steps", type=COUNT, default=DEFAULT_STEPS, help="sampling steps")
    parser.add_argument("--guidance", type=FINITE, default=1.0)
    parser.add_argument("--seed", type=NATURAL, default=0)
    parser.add_argument("--force", action="store_true", help="replace an existing report")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    claim_outputs({"--out": args.out, "--out (its .md table)": args.out.with_suffix(".md")}, args.force)
    with progress_bar("evaluate", "take") as progress:
        report = evaluate(args.checkpoint, args.data, args.split, fgd_encoder=args.fgd_encoder,
                          emotion_probe=args.emotion_probe, steps=args.steps, guidance=args.guidance,
                          seed=args.seed, progress=progress)
    table = write_report(report, args.out)
    print(markdown(report))
    print(f"wrote {args.out} and {table}")
    return 0
