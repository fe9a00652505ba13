"""``ohgesture train-fgd``: train the motion autoencoder whose latent space FGD is measured in."""

from __future__ import annotations

import argparse
from pathlib import Path

from ohgesture.cli.options import COUNT, NATURAL, POSITIVE
from ohgesture.cli.outputs import claim_new_folder
from ohgesture.data.windows import motion_windows
from ohgesture.metrics import train_motion_encoder


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "train-fgd", help="train the FGD motion encoder on a cache",
        description="Train the 1-D convolutional autoencoder of FGD (BEAT's setting: 34-frame windows at "
                    "15 fps, latent 300; L1 reconstruction + 0.1 velocity loss) on the real motion of a "
                    "feature cache, and save it as a checkpoint directory.")
    parser.add_argument("--data", type=Path, required=True, help="feature cache (ohgesture preprocess)")
    parser.add_argument("--out", type=Path, required=True, help="checkpoint directory to write")
    parser.add_argument("--split", default="train", help="split to train on (default train)")
    parser.add_argument("--window", type=COUNT, default=34, help="window length in frames (default 34)")
    parser.add_argument("--stride", type=COUNT, default=10, help="window stride in frames (default 10)")
    parser.add_argument("--latent", type=COUNT, default=300, help="latent size (default 300)")
    parser.add_argument("--steps", type=COUNT, default=10000, help="training steps (default 10000)")
    parser.add_argument("--batch-size", type=COUNT, default=128)
    parser.add_argument("--lr", type=POSITIVE, default=3e-4)
    parser.add_argument("--seed", type=NATURAL, default=0)
    parser.add_argument("--force", action="store_true", help="replace an existing checkpoint")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    claim_new_folder(args.out, args.force)
    windows, _ = motion_windows(args.data, args.split, args.window, args.stride)
    print(f"training the FGD encoder on {len(windows)} windows of {args.window} frames x {windows.shape[-1]}")
    train_motion_encoder(windows, args.out, steps=args.steps, batch_size=args.batch_size, lr=args.lr,
                         seed=args.seed, latent=args.latent)
    print(f"saved {args.out}")
    return 0
