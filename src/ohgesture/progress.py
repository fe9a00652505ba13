"""Progress bars that suit where they are shown.

On a terminal a tqdm bar redraws itself in place, ten times a second. In a log (stderr redirected to a
file or a pipe, as in CI or under nohup) every redraw would be one more carriage return: a demo's log
grew to 1 MB of them. There the bar writes a whole line (newline-terminated) at most every
``LOG_INTERVAL`` seconds instead.
"""

from __future__ import annotations

import sys
from typing import IO, Any

from tqdm import tqdm

LOG_INTERVAL = 10.0


class _Lines:
    """A text stream for tqdm that turns its in-place redraws (``\\r``) into new lines."""

    def __init__(self, stream: IO[str]):
        self.stream = stream

    def write(self, text: str) -> int:
        return self.stream.write(text.replace("\r", "\n"))

    def flush(self) -> None:
        self.stream.flush()


def interactive(stream: IO[str]) -> bool:
    return bool(getattr(stream, "isatty", lambda: False)())


def progress_bar(iterable: Any = None, **options: Any) -> tqdm:
    """``tqdm(iterable, **options)``, writing one line every ``LOG_INTERVAL`` seconds when its stream
    (default stderr) is not a terminal."""
    stream = options.pop("file", None) or sys.stderr
    if interactive(stream):
        return tqdm(iterable, file=stream, **options)
    return tqdm(iterable, file=_Lines(stream), mininterval=LOG_INTERVAL, maxinterval=LOG_INTERVAL,
                dynamic_ncols=False, **options)
