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
    bars: list[tqdm] = []

    def progress(done: int, total: int) -> None:
        if not bars:
            bars.append(tqdm(desc=description, unit=unit, total=total))
        bars[0].total = total
        bars[0].update(done - bars[0].n)

    try:
        yield progress
    finally:
        for bar in bars:
            bar.close()
