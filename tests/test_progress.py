"""Progress bars: redrawn in place on a terminal, a line every few seconds in a log."""

from __future__ import annotations

import io
import time

from ohgesture.progress import LOG_INTERVAL, progress_bar


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def run_steps(stream: io.StringIO, seconds: float = 1.5, steps: int = 300) -> str:
    for _ in progress_bar(range(steps), file=stream, desc="work", unit="step"):
        time.sleep(seconds / steps)
    return stream.getvalue()


def test_in_a_log_the_bar_writes_whole_lines_seconds_apart_not_one_per_step():
    log = run_steps(io.StringIO())
    assert "\r" not in log
    lines = [line for line in log.split("\n") if line]
    # 1.5 s of work is less than one interval: the first line and the final one, nothing between
    assert LOG_INTERVAL >= 5 and len(lines) == 2, lines
    assert "0/300" in lines[0] and "300/300" in lines[-1]


def test_on_a_terminal_the_bar_redraws_in_place_often():
    shown = run_steps(Terminal())
    assert shown.count("\r") > 5 and "300/300" in shown
