"""Shared by the commands: outputs are claimed before any work; progress bars.

:func:`claim_outputs` is the one check every command runs on what it will write, before it reads or
computes anything: two outputs naming the same file, an output that is one of the inputs, an existing
file without ``--force``, a file where a folder is wanted (or the reverse), and a folder that cannot be
written are each refused in one line. The files claimed without ``--force`` are then never replaced,
not even by another run that creates them meanwhile (:func:`ohgesture.atomic.refuse_replacing`).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path

from tqdm import tqdm

from ohgesture.atomic import refuse_replacing
from ohgesture.errors import InputFileError
from ohgesture.progress import progress_bar as make_bar

Named = Mapping[str, "Path | None"]


def claim_outputs(files: Named, force: bool, *, folders: Named | None = None,
                  inputs: Named | None = None) -> None:
    """Check the output ``files`` and ``folders`` (option name -> path; None entries are ignored).

    A folder output that exists must be a folder; whether it may be written into is the command's rule.
    """
    outputs = {name: Path(path) for name, path in {**files, **(folders or {})}.items() if path is not None}
    _refuse_collisions(outputs, {name: Path(p) for name, p in (inputs or {}).items() if p is not None})
    for name, path in outputs.items():
        wants_folder = folders is not None and name in folders
        if path.is_dir() and not wants_folder:
            raise InputFileError(path, f"is a folder; {name} names a file to write")
        if path.exists() and wants_folder and not path.is_dir():
            raise InputFileError(path, f"is a file; {name} names a folder to write")
        if path.exists() and not force and not wants_folder:
            raise InputFileError(path, "exists already (use --force to replace it)")
        _check_writable(path, path if wants_folder else path.parent)
    if not force:
        refuse_replacing(path for name, path in outputs.items() if folders is None or name not in folders)


def refuse_existing(path: Path, force: bool) -> None:
    """:func:`claim_outputs` for a command with one output file, ``--out``."""
    claim_outputs({"--out": path}, force)


def claim_new_folder(path: Path, force: bool) -> None:
    """:func:`claim_outputs` for a folder written whole (a checkpoint): an existing one needs ``--force``."""
    claim_outputs({}, force, folders={"--out": path})
    if path.exists() and not force:
        raise InputFileError(path, "exists already (use --force to replace it)")


def _refuse_collisions(outputs: dict[str, Path], inputs: dict[str, Path]) -> None:
    seen: dict[str, str] = {}
    for name, path in outputs.items():
        key = os.path.realpath(path)
        if key in seen:
            raise InputFileError(path, f"is named by both {seen[key]} and {name}: give each output its file")
        seen[key] = name
    for name, path in inputs.items():
        if os.path.realpath(path) in seen:
            raise InputFileError(path, f"is the input {name} and the output {seen[os.path.realpath(path)]}")


def _check_writable(output: Path, folder: Path) -> None:
    """Raise unless a file can be created in ``folder`` or in the nearest folder above it that exists."""
    existing = folder.absolute()
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise InputFileError(output, f"cannot be written: {existing} is a file, not a folder")
    try:
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as error:
        raise InputFileError(output, f"cannot be written in {existing} ({error.strerror or error})") from None


@contextlib.contextmanager
def progress_bar(description: str, unit: str) -> Iterator[Callable[[int, int], None]]:
    """A tqdm bar, handed out as the ``progress(done, total)`` callback the library functions take.

    The bar appears at the first report, so an input error found before any work is the only line.
    """
    bar: tqdm | None = None

    def progress(done: int, total: int) -> None:
        nonlocal bar
        if bar is None:
            bar = make_bar(desc=description, unit=unit, total=total)
        bar.total = total
        bar.update(done - bar.n)

    try:
        yield progress
    finally:
        if bar is not None:
            bar.close()
