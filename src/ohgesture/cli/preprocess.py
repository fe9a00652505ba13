"""``ohgesture preprocess``: turn a corpus into a feature cache (one file per take + index.json)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ohgesture.cli.options import COUNT, NATURAL, POSITIVE
from ohgesture.cli.outputs import claim_outputs, progress_bar
from ohgesture.data.datasets import CORPORA
from ohgesture.data.preprocess import PreprocessSettings, preprocess, with_fps
from ohgesture.motion import Representation


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "preprocess", help="turn a corpus into a feature cache",
        description="Read a corpus (BEAT, ZEGGS, BEAT2, Bandai or a folder of your own recordings) and "
                    "write motion, audio and text features per take, with an index and train-split "
                    "statistics. Re-running skips finished takes; bad takes are listed, not lost.")
    parser.add_argument("--dataset", choices=CORPORA, required=True)
    parser.add_argument("--root", type=Path, required=True, help="the corpus folder")
    parser.add_argument("--out", type=Path, required=True, help="the cache folder to write")
    parser.add_argument("--fps", type=POSITIVE, help="motion frame rate (default: beat/beat2/bandai 15, "
                                                  "zeggs/folder 20)")
    parser.add_argument("--rotation", choices=["6d", "quat", "axis_angle"], default="6d")
    parser.add_argument("--positions", action="store_true", help="add root-relative joint positions")
    parser.add_argument("--velocities", action="store_true", help="add joint velocities")
    parser.add_argument("--root-trajectory", action="store_true", help="add the root trajectory group")
    parser.add_argument("--speech-encoder", default="whisper",
                        help="whisper (shipped), wav2vec2, wavlm, hubert, or none")
    parser.add_argument("--speech-encoder-path", help="local model folder for wav2vec2/wavlm/hubert")
    parser.add_argument("--layer", type=NATURAL, help="hidden layer of the speech encoder (default last)")
    parser.add_argument("--no-acoustic", action="store_true", help="leave out mel/MFCC/prosody/onsets")
    parser.add_argument("--no-text", action="store_true", help="leave out transcript features")
    parser.add_argument("--mirror", action="store_true", help="add mirrored train takes (ZEGGS)")
    parser.add_argument("--speakers", help="BEAT speaker ids, comma-separated (e.g. 2,4,6,8)")
    parser.add_argument("--upper-body", action="store_true", help="ZEGGS/BEAT2: upper-body joints only")
    parser.add_argument("--split-file", type=Path, help="BEAT: CSV name,split overriding the split rule")
    parser.add_argument("--workers", type=COUNT, default=1, help="parallel worker processes")
    parser.add_argument("--force", action="store_true",
                        help="rebuild a cache that was made with other settings (runs on it cannot resume)")
    parser.set_defaults(run=run)


def corpus_options(args: argparse.Namespace) -> dict[str, object]:
    """The dataset-specific discovery options the command line was given."""
    options: dict[str, object] = {}
    if args.speakers:
        options["speakers"] = tuple(int(s) for s in args.speakers.split(","))
    if args.upper_body:
        options["upper_body"] = True
    if args.split_file:
        options["split_file"] = args.split_file
    return options


def run(args: argparse.Namespace) -> int:
    representation = Representation(rotation=args.rotation, positions=args.positions,
                                    velocities=args.velocities, root=args.root_trajectory)
    encoder = None if args.speech_encoder.lower() == "none" else args.speech_encoder
    settings = with_fps(PreprocessSettings(
        representation=representation, acoustic=not args.no_acoustic, speech_encoder=encoder,
        speech_encoder_path=args.speech_encoder_path, speech_encoder_layer=args.layer,
        text=not args.no_text, mirror=args.mirror), args.dataset, args.fps)
    claim_outputs({}, args.force, folders={"--out": args.out})
    with progress_bar(f"preprocess {args.dataset}", "take") as progress:
        index = preprocess(args.dataset, args.root, args.out, settings, workers=args.workers,
                           force=args.force,
                           progress=progress, **corpus_options(args))
    splits = {}
    for take in index["takes"]:
        splits[take["split"]] = splits.get(take["split"], 0) + 1
    summary = ", ".join(f"{count} {split}" for split, count in sorted(splits.items()))
    print(f"cached {len(index['takes'])} takes ({summary}) at {index['fps']:g} fps in {args.out}")
    for skipped in index["skipped"]:
        print(f"skipped {skipped['name']}: {skipped['reason']}")
    return 0
