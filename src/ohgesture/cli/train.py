"""``ohgesture train``: train an OHGesture or EMoG denoiser on a feature cache.

Runs the same on one process and under ``torchrun --nproc_per_node=K -m ohgesture train ...``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ohgesture.cli.options import COUNT, POSITIVE
from ohgesture.cli.outputs import claim_outputs
from ohgesture.config import load_config
from ohgesture.errors import InputFileError
from ohgesture.train import CHECKPOINT, Trainer
from ohgesture.training_config import TrainConfig


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "train", help="train a gesture model on a feature cache",
        description="Train a denoiser (configs/*.yaml: ohgesture_zeggs, emog_beat, *_tiny) on a cache made "
                    "by `ohgesture preprocess`. Any config key can be overridden: train.lr=1e-4 "
                    "model.ohgesture.layers=4. Multi-GPU: torchrun --nproc_per_node=K -m ohgesture train ...")
    parser.add_argument("--config", type=Path, required=True, help="YAML config")
    parser.add_argument("--data", type=Path, required=True, help="feature cache")
    parser.add_argument("--out", type=Path, required=True, help="run folder (checkpoint/, logs/)")
    parser.add_argument("--max-steps", type=COUNT, help="train this many steps in all (sets train.steps)")
    parser.add_argument("--max-minutes", type=POSITIVE,
                        help="stop (with a checkpoint) after this many minutes")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out where it stopped")
    parser.add_argument("--force", action="store_true", help="start afresh over an existing run")
    parser.add_argument("overrides", nargs="*", metavar="KEY=VALUE", help="config overrides")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    overrides = list(args.overrides)
    if args.max_steps is not None:
        overrides.append(f"train.steps={args.max_steps}")
    config = load_config(TrainConfig, args.config, overrides)
    claim_outputs({}, args.force, folders={"--out": args.out})
    if (args.out / CHECKPOINT).exists() and not (args.resume or args.force):
        raise InputFileError(args.out, "holds a run already (--resume continues it, --force restarts)")
    trainer = Trainer(config, args.data, args.out, resume=args.resume)
    history = trainer.fit(max_minutes=args.max_minutes)
    if trainer.process.main and history:
        print(f"step {trainer.step}: loss {history[-1]:.4f} (first {history[0]:.4f}); "
              f"checkpoint {trainer.checkpoint_dir}")
    return 0
