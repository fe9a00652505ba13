"""``ohgesture transcribe WAV --out words.json|words.TextGrid``: the spoken words and their times, offline."""

from __future__ import annotations

import argparse
from pathlib import Path

from ohgesture.cli.outputs import claim_outputs
from ohgesture.errors import ConfigError

OUTPUT_SUFFIXES = (".json", ".textgrid")


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "transcribe",
        help="recognise the words of a speech recording, with times",
        description="Recognise the words of a speech recording and their times, offline (Whisper tiny.en), "
        "and write them as JSON or a Praat TextGrid.",
    )
    parser.add_argument("audio", type=Path, metavar="WAV", help="speech audio (any rate, width, channels)")
    parser.add_argument(
        "--out", type=Path, required=True, help="words.json or words.TextGrid (format from the suffix)"
    )
    parser.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ohgesture.features.asr import transcribe
    from ohgesture.features.audio import load_audio
    from ohgesture.features.text import SAMPLE_RATE, write_json, write_textgrid

    out: Path = args.out
    suffix = out.suffix.lower()
    if suffix not in OUTPUT_SUFFIXES:
        raise ConfigError(f"--out {out}: the suffix must be .json or .TextGrid")
    claim_outputs({"--out": out}, args.force, inputs={"WAV": args.audio})
    audio = load_audio(args.audio, sr=SAMPLE_RATE)
    words = transcribe(audio, progress=True)
    if suffix == ".json":
        write_json(words, out)
    else:
        write_textgrid(words, out, duration=len(audio) / SAMPLE_RATE)
    print(f"{len(words)} words -> {out}")
    return 0
