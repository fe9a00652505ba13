"""Shared by the commands: nothing existing is overwritten without ``--force``; progress bars."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from pathlib import Path

from tqdm import tqdm

from ohgesture.errors import InputFileError


def refuse_existing(path: Path, force: bool) -> None:
    """Raise when ``path`` exists and ``--force`` was not given, or when its folder cannot be made."""
    if path.exists() and not force:
        raise InputFileError(path, "exists already (use --force to replace it)")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise InputFileError(path, f"cannot create its folder ({error.strerror or error})") from None


@contextlib.contextmanager
def progress_bar(description: str, unit: str) -> Iterator[Callable[[int, int], None]]:
    """A tqdm bar, handed out as the ``progress(done, total)`` callback the library functions take.

    The bar appears at the first report, so an input error found before any work is the only line.
    """
    bar: tqdm | None = None

    def progress(done: int, total: int) -> None:
        nonlocal bar
        if bar is None:
            bar = tqdm(desc=description, unit=unit, total=total)
        bar.total = total
        bar.update(done - bar.n)

    try:
        yield progress
    finally:
        if bar is not None:
            bar.close()
