"""The ``ohgesture`` command line: a thin layer that parses arguments and calls the library.

Each subcommand lives in its own module of this package with two functions, ``add_parser(subparsers)``
and ``run(args) -> int``; :data:`COMMANDS` lists them in the order ``--help`` shows. Errors caused by
the user's input (:class:`~ohgesture.errors.OhgestureError`) print one line and exit with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from ohgesture import __version__
from ohgesture.errors import OhgestureError

COMMANDS = ["demo", "synthesize", "preprocess", "train", "generate", "evaluate", "render", "view",
            "export", "retarget", "transcribe", "train-fgd", "train-emotion-probe", "info"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ohgesture", description="Emotive co-speech 3D gesture generation with diffusion models."
    )
    parser.add_argument("--version", action="version", version=f"ohgesture {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        module = importlib.import_module(f"ohgesture.cli.{name.replace('-', '_')}")
        module.add_parser(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        return int(args.run(args) or 0)
    except OhgestureError as error:
        print(f"ohgesture {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"ohgesture {args.command}: interrupted", file=sys.stderr)
        return 130
