"""Progress reporting: a tqdm bar on a terminal, a few plain lines anywhere else.

A carriage-return bar piped into a log file or a CI console becomes thousands of
updates on one line. The rule used by every command (``run``, ``replay``,
``compare``, ``sweep``): draw a bar only when standard error is a terminal
(``sys.stderr.isatty()``); otherwise print one plain line each time another
``step_pct`` per cent of the work is done (and one at the end), e.g.
``sweep: 40% (26/64 runs) running 2 failed 1``.
"""

from __future__ import annotations

import math
import sys
from typing import TextIO

__all__ = ["Progress"]


class Progress:
    """Counts ``total`` units of work; optional ``running`` / ``failed`` counters.

    ``enabled=False`` prints nothing (``--quiet``). ``stream`` (default: standard
    error at construction) is where the bar or the plain lines go; ``write`` prints
    a message line to standard output without breaking the bar.
    """

    def __init__(
        self,
        total: int,
        desc: str,
        *,
        enabled: bool = True,
        unit: str = "it",
        leave: bool = True,
        step_pct: float = 5.0,
        stream: TextIO | None = None,
    ) -> None:
        self.total = max(0, int(total))
        self.desc = desc
        self.unit = unit
        self.done = 0
        self.running: int | None = None
        self.failed: int | None = None
        self._stream = stream if stream is not None else sys.stderr
        self._enabled = enabled
        self._step = max(1, math.ceil(self.total * step_pct / 100.0)) if self.total else 1
        self._next_line_at = self._step
        self._closed = False
        self._printed_done: int | None = None
        self._bar = None
        if enabled and _isatty(self._stream):
            from tqdm import tqdm

            self._bar = tqdm(total=self.total, desc=desc, unit=unit, leave=leave, file=self._stream)

    @property
    def is_bar(self) -> bool:
        return self._bar is not None

    def update(self, n: int = 1) -> None:
        self.done += n
        if self._bar is not None:
            self._bar.update(n)
        elif self._enabled and self.done >= self._next_line_at:
            self._line()
            while self._next_line_at <= self.done:
                self._next_line_at += self._step

    def set_counts(self, *, running: int | None = None, failed: int | None = None) -> None:
        """Counters shown beside the bar (or in the next plain line)."""
        if running is not None:
            self.running = running
        if failed is not None:
            self.failed = failed
        if self._bar is not None:
            post = {}
            if self.running is not None:
                post["running"] = self.running
            if self.failed is not None:
                post["failed"] = self.failed
            self._bar.set_postfix(post, refresh=False)

    def write(self, text: str) -> None:
        """One message line on standard output (above the bar, if there is one)."""
        if self._bar is not None:
            self._bar.write(text, file=sys.stdout)
        else:
            print(text, flush=True)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._bar is not None:
            self._bar.close()
        elif self._enabled and self._printed_done != self.done:
            self._line()  # the final count, unless the last plain line showed it

    def _line(self) -> None:
        pct = 100.0 * self.done / self.total if self.total else 100.0
        text = f"{self.desc}: {pct:3.0f}% ({self.done}/{self.total} {self.unit})"
        if self.running is not None:
            text += f" running {self.running}"
        if self.failed is not None:
            text += f" failed {self.failed}"
        print(text, file=self._stream, flush=True)
        self._printed_done = self.done

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _isatty(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False
