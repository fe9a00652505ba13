"""The ``ohgesture`` command line: a thin layer that parses arguments and calls the library.

Each subcommand lives in its own module of this package with two functions, ``add_parser(subparsers)``
and ``run(args) -> int``; :data:`COMMANDS` lists them, with their one-line summaries, in the order
``--help`` shows. Only the module of the command being run is imported: the others are listed by
summary, so ``ohgesture --help`` loads no model code and a light command starts in well under a second.
Errors caused by the user's input (:class:`~ohgesture.errors.OhgestureError`), a bad option value, and a
failure of the system to write (a full disk, a folder without write permission) print one line and exit
with status 2; a warning is one line too.
"""

from __future__ import annotations

import argparse
import contextvars
import importlib
import os
import sys
import warnings
from collections.abc import Sequence

# OpenMP threads that spin while they wait for work (libgomp's default) collapse when other processes
# share the cores: a paper-size forward pass took 3.7 s instead of 0.14 s on this project's loaded
# 2-core machine (docs/PERFORMANCE.md). Waiting passively costs little on an idle machine. It must be
# set before torch is imported, since libgomp reads it once; a user's own setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from ohgesture import __version__
from ohgesture.cli.options import OneLineParser
from ohgesture.errors import OhgestureError


def _numba_cache_fallback() -> None:
    """Point numba at a temporary folder when its own cache folder cannot be written.

    librosa's numba functions are compiled once (about 20 s) and cached beside librosa's sources or,
    where those are read-only, in ``$XDG_CACHE_HOME/numba`` (``~/.cache/numba``). Where neither can be
    written (a read-only install and home, as in some containers) importing librosa fails outright
    ("no locator available"); a temporary folder keeps ``evaluate`` (BeatAlign's onsets) working. A
    user's own ``NUMBA_CACHE_DIR`` wins; a writable home is left as numba uses it.
    """
    if "NUMBA_CACHE_DIR" in os.environ:
        return
    folder = os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "numba")
    while not os.path.exists(folder) and os.path.dirname(folder) != folder:
        folder = os.path.dirname(folder)  # the nearest existing folder decides whether numba can create it
    if not (os.path.isdir(folder) and os.access(folder, os.W_OK)):
        import tempfile

        os.environ["NUMBA_CACHE_DIR"] = os.path.join(tempfile.gettempdir(), f"numba-cache-{os.getuid()}")


_numba_cache_fallback()

# name -> the summary ``--help`` lists (each module's parser states the same; a test keeps them equal)
COMMANDS = {
    "demo": "synthetic data -> train a tiny model -> generate -> render -> evaluate",
    "synthesize": "write a synthetic paired speech + gesture corpus",
    "preprocess": "turn a corpus into a feature cache",
    "train": "train a gesture model on a feature cache",
    "generate": "generate gestures for a speech recording",
    "evaluate": "score a checkpoint on a cache split, with baselines",
    "render": "render a BVH motion to an MP4 video, with its speech",
    "view": "write an offline web page that plays a BVH motion with its speech",
    "export": "write a motion as glTF (GLB) or FBX, with a mannequin body",
    "retarget": "move a motion onto another rig (Mixamo, VRM, SMPL-X, or your own)",
    "transcribe": "recognise the words of a speech recording, with times",
    "train-fgd": "train the FGD motion encoder on a cache",
    "train-emotion-probe": "train the emotion-recognisability probe on a cache",
    "info": "summarise a BVH, audio file, checkpoint or cache",
    "serve": "serve a checkpoint over HTTP and a live WebSocket stream, with a browser page",
}


def command_module(name: str):
    return importlib.import_module(f"ohgesture.cli.{name.replace('-', '_')}")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser: ``command`` with its full arguments (its module imported), the others by summary."""
    parser = argparse.ArgumentParser(
        prog="ohgesture", description="Emotive co-speech 3D gesture generation with diffusion models."
    )
    parser.add_argument("--version", action="version", version=f"ohgesture {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    for name, summary in COMMANDS.items():
        if name == command:
            command_module(name).add_parser(subparsers)
        else:
            subparsers.add_parser(name, help=summary)
    return parser


def chosen_command(argv: Sequence[str]) -> str | None:
    """The command named by the first argument that is not an option (the top-level options,
    ``--help`` and ``--version``, take no value), or None."""
    first = next((argument for argument in argv if not argument.startswith("-")), None)
    return first if first in COMMANDS else None


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(chosen_command(argv))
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
