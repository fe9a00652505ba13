"""``ohgesture train-emotion-probe``: the classifier that tells whether generated motion shows its emotion."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ohgesture.cli.options import COUNT
from ohgesture.cli.outputs import claim_new_folder
from ohgesture.data.windows import Cache, motion_windows
from ohgesture.errors import OhgestureError
from ohgesture.metrics import evaluate_probe, train_emotion_probe


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "train-emotion-probe", help="train the emotion-recognisability probe on a cache",
        description="Fit a classifier to real motion windows by emotion label (train split) and report "
                    "its accuracy and confusion matrix on the held-out splits.")
    parser.add_argument("--data", type=Path, required=True, help="feature cache (ohgesture preprocess)")
    parser.add_argument("--out", type=Path, required=True, help="checkpoint directory to write")
    parser.add_argument("--window", type=COUNT, default=34, help="window length in frames (default 34)")
    parser.add_argument("--stride", type=COUNT, default=10, help="window stride in frames (default 10)")
    parser.add_argument("--force", action="store_true", help="replace an existing checkpoint")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    claim_new_folder(args.out, args.force)
    cache = Cache(args.data)
    names = cache.label_names()
    windows, labels = motion_windows(cache, "train", args.window, args.stride)
    known = labels >= 0
    if len(np.unique(labels[known])) < 2:
        raise OhgestureError(f"{args.data}: the train split needs windows of at least two emotions")
    probe = train_emotion_probe(windows[known], labels[known], len(names), args.out, label_names=names)
    count = len(np.unique(labels[known]))
    print(f"trained on {int(known.sum())} windows of {count} emotions; saved {args.out}")
    for split in ("val", "test"):
        if not cache.takes(split):
            continue
        held_out, truth = motion_windows(cache, split, args.window, args.stride)
        report = evaluate_probe(probe, held_out[truth >= 0], truth[truth >= 0])
        print(f"{split}: accuracy {report['accuracy']:.3f} on {int((truth >= 0).sum())} windows")
        print(confusion_table(np.asarray(report["confusion"]), names))
    return 0


def confusion_table(confusion: np.ndarray, names: list[str]) -> str:
    """A Markdown table: rows are true emotions, columns predicted."""
    used = [i for i in range(len(names)) if confusion[i].sum() or confusion[:, i].sum()]
    lines = ["| true \\ predicted | " + " | ".join(names[i] for i in used) + " |",
             "|---" * (len(used) + 1) + "|"]
    lines += [f"| {names[i]} | " + " | ".join(str(int(confusion[i, j])) for j in used) + " |" for i in used]
    return "\n".join(lines)
