"""``ohgesture info FILE``: a short summary of a BVH or audio file, a checkpoint or a feature cache."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ohgesture.errors import InputFileError

AUDIO_SUFFIXES = {".wav", ".flac", ".ogg", ".mp3"}


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("info", help="summarise a BVH, audio file, checkpoint or cache",
                                   description=__doc__)
    parser.add_argument("file", type=Path, help="a .bvh or audio file, a checkpoint or cache directory")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    path: Path = args.file
    if not path.exists():
        raise InputFileError(path, "no such file")
    suffix = path.suffix.lower()
    if path.is_dir():
        summary = folder_summary(path)
    elif suffix == ".bvh":
        summary = bvh_summary(path)
    elif suffix in AUDIO_SUFFIXES:
        from ohgesture.features.audio import audio_summary  # imported here, as below: info starts fast

        summary = {"file": str(path), **audio_summary(path)}
    else:
        raise InputFileError(path, "unknown file type (expected .bvh, .wav, .flac, .ogg or .mp3)")
    for key, value in summary.items():
        print(f"{key:>11}: {value}")
    return 0


def bvh_summary(path: Path) -> dict[str, object]:
    from ohgesture.motion import read_bvh

    motion = read_bvh(path)
    skeleton = motion.skeleton
    layouts: dict[str, int] = {}
    for channels in skeleton.channels:
        key = " ".join(channels) or "(none)"
        layouts[key] = layouts.get(key, 0) + 1
    channel_text = "; ".join(f"{count} x [{layout}]" for layout, count in layouts.items())
    names = ", ".join(skeleton.names[:6]) + (", ..." if skeleton.num_joints > 6 else "")
    return {
        "file": str(path),
        "frames": motion.num_frames,
        "fps": f"{motion.fps:g}",
        "duration": f"{motion.duration:.3f} s",
        "joints": f"{skeleton.num_joints} ({names})",
        "end sites": len(skeleton.end_sites),
        "channels": f"{sum(len(c) for c in skeleton.channels)} per frame: {channel_text}",
    }


def cache_summary(path: Path, index: dict) -> dict[str, object]:
    splits: dict[str, int] = {}
    for take in index["takes"]:
        splits[take["split"]] = splits.get(take["split"], 0) + 1
    return {"cache": str(path), "dataset": index["dataset"], "fps": f"{index['fps']:g}",
            "takes": ", ".join(f"{n} {s}" for s, n in sorted(splits.items())),
            "skipped": len(index["skipped"]),
            "features": ", ".join(f"{k} {v}" for k, v in index["features"].items()),
            "labels": ", ".join(index["labels"]["names"])}


def folder_summary(path: Path) -> dict[str, object]:
    """A checkpoint directory (config.json) or a feature cache (index.json)."""
    if (path / "index.json").exists():
        try:
            return cache_summary(path, json.loads((path / "index.json").read_text(encoding="utf-8")))
        except (OSError, ValueError, KeyError, TypeError) as error:
            raise InputFileError(path / "index.json", f"is not a cache index ({error!r})") from None
    return checkpoint_summary(path)


def checkpoint_summary(path: Path) -> dict[str, object]:
    """A checkpoint, checked as loading checks it but from the tensors' headers, without torch (see
    :mod:`ohgesture.checkpoint_files`): whether the weights fit config.json is what their header records
    of the model they were saved as. Weights saved before they recorded it are loaded into the model
    config.json builds, as generation does."""
    from ohgesture.checkpoint_files import ARCHITECTURE, GESTURE_MODEL, inspect_checkpoint

    files = inspect_checkpoint(path)
    config = files.config
    if config.get("format") != GESTURE_MODEL:
        return {"checkpoint": str(path), "contents": ", ".join(sorted(config)),
                "parameters": f"{files.weights.numel:,}"}
    fit = "fit config.json (the model they were saved as)"
    if ARCHITECTURE not in files.weights.metadata:
        from ohgesture.pipeline import GesturePipeline

        GesturePipeline(path)  # the checks generation runs too
        fit = "fit config.json (loaded into the model it builds)"
    steps = config.get("trained_steps")
    if steps is None:  # checkpoints from before config.json recorded it
        from ohgesture.checkpoint import load_checkpoint

        state = load_checkpoint(path).trainer_state()
        steps = state["step"] if state else None
    return {"checkpoint": str(path), "model": config["model"], "parameters": f"{files.weights.numel:,}",
            "weights": fit, "trained": "unknown" if steps is None else f"{steps} steps",
            "fps": f"{config['fps']:g}", "clip": f"{config['clip_frames']} frames",
            "skeleton": f"{len(config['joints'])} of {files.skeleton.num_joints} joints generated",
            "audio": " + ".join(config["audio_features"]) + (" + text" if config["text"] else ""),
            "emotions": ", ".join(config["labels"]["names"]),
            "speakers": ", ".join(f"{i} {name}" for i, name in enumerate(config.get("speakers") or []))
            or "none"}
