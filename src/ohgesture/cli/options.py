"""Parse-time types for numeric options: a bad value is refused before any work, with its valid range.

Every command builds its numeric options with :func:`number`, so ``--steps 0``, ``--fps -5``,
``--guidance nan`` or ``--seed -1`` stop at parsing with one line naming the option and the range,
and leave nothing behind (no folder, no half-done work).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def number(kind: type[int] | type[float], minimum: float | None = None, maximum: float | None = None,
           *, above: bool = False) -> Callable[[str], int | float]:
    """An argparse ``type`` reading a finite ``kind`` in ``[minimum, maximum]``.

    ``above=True`` excludes ``minimum`` itself (``number(float, 0, above=True)`` is "more than 0").
    """

    def parse(text: str) -> int | float:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {_article(kind)} number") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
        too_low = minimum is not None and (value <= minimum if above else value < minimum)
        too_high = maximum is not None and value > maximum
        if too_low or too_high:
            raise argparse.ArgumentTypeError(f"{text} is outside {_range(minimum, maximum, above)}")
        return value

    return parse


def _article(kind: type) -> str:
    return "a whole" if kind is int else "a"


def _range(minimum: float | None, maximum: float | None, above: bool) -> str:
    if maximum is None:
        return f"the valid range ({'more than' if above else 'at least'} {minimum:g})"
    if minimum is None:
        return f"the valid range (at most {maximum:g})"
    return f"the valid range {'(' if above else '['}{minimum:g}, {maximum:g}]"


COUNT = number(int, 1)
"""Counts of steps, takes, frames, workers: 1 or more."""
NATURAL = number(int, 0)
"""Random seeds: 0 or more (numpy and torch take no negative seed)."""
POSITIVE = number(float, 0, above=True)
"""Rates, durations, learning rates: more than 0."""
FINITE = number(float)
"""Any finite number (guidance gamma: 1 is the conditional model, above 1 amplifies, below dampens)."""
FRACTION = number(float, 0, 1)
"""Weights in [0, 1] (the emotion mix: 1 = --emotion, 0 = --emotion-to)."""


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line (``ohgesture CMD: error: ...``), exit status 2.

    ``--help`` still shows the usage; an error shows only what is wrong, like every other error.
    """

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")
