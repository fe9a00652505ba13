"""The ``ohgesture`` command line: a thin layer that parses arguments and calls the library.

Each subcommand lives in its own module of this package with two functions, ``add_parser(subparsers)``
and ``run(args) -> int``; :data:`COMMANDS` lists them in the order ``--help`` shows. Errors caused by
the user's input (:class:`~ohgesture.errors.OhgestureError`), a bad option value, and a failure of the
system to write (a full disk, a folder without write permission) print one line and exit with status 2;
a warning is one line too.
"""

from __future__ import annotations

import argparse
import contextvars
import importlib
import sys
import warnings
from collections.abc import Sequence

from ohgesture import __version__
from ohgesture.cli.options import OneLineParser
from ohgesture.errors import OhgestureError

COMMANDS = ["demo", "synthesize", "preprocess", "train", "generate", "evaluate", "render", "view",
            "export", "retarget", "transcribe", "train-fgd", "train-emotion-probe", "info"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ohgesture", description="Emotive co-speech 3D gesture generation with diffusion models."
    )
    parser.add_argument("--version", action="version", version=f"ohgesture {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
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
    prefix = f"ohgesture {args.command}"
    try:
        with warnings.catch_warnings():
            warnings.showwarning = lambda message, *_: print(f"{prefix}: warning: {message}", file=sys.stderr)
            # the run's own context: the outputs it claims (ohgesture.atomic) are scoped to it
            return int(contextvars.copy_context().run(args.run, args) or 0)
    except OhgestureError as error:
        print(f"{prefix}: error: {error}", file=sys.stderr)
        return 2
    except OSError as error:  # the system refused a read or write the checks could not foresee (disk full)
        where = f"{error.filename}: " if error.filename else ""
        print(f"{prefix}: error: {where}{error.strerror or error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prefix}: interrupted", file=sys.stderr)
        return 130
