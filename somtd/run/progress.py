"""Progress of a long run: a tqdm bar on a terminal, plain lines in a log file.

In a log file (stderr not a terminal) tqdm writes a line per refresh; ``Progress`` writes one plain line every
10% of the episodes or every 10 seconds, whichever comes first, and a last line at the end.
"""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO

from tqdm import tqdm


class Progress:
    """Episodes done out of ``total``, with a few figures (episode, return, steps/s) shown beside them."""

    every_seconds = 10.0
    """Plain mode: at most this long between lines."""
    every_fraction = 0.1
    """Plain mode: a line each time this fraction of the total is done."""

    def __init__(self, total: int, initial: int, name: str, stream: TextIO | None = None) -> None:
        """Start at ``initial`` of ``total`` episodes; ``name`` labels the lines (the run directory's name)."""
        self.stream = stream if stream is not None else sys.stderr
        self.total, self.n, self.name = total, initial, name
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.bar: Any = None
        if self.tty:
            self.bar = tqdm(total=total, initial=initial, unit="ep", desc=name, file=self.stream, dynamic_ncols=True)
        self._last_time = time.monotonic()
        self._last_mark = self._mark(initial)
        self._figures: dict[str, Any] = {}
        self._printed = initial  # the count of the last plain line

    def _mark(self, n: int) -> int:
        step = max(1, int(self.total * self.every_fraction))
        return n // step

    def update(self, done: int, **figures: Any) -> None:
        """``done`` more episodes finished; ``figures`` are shown beside the count (``ret="-52.0"``)."""
        self.n += done
        self._figures = figures
        if self.bar is not None:
            self.bar.update(done)
            self.bar.set_postfix(**figures)
            return
        now = time.monotonic()
        mark = self._mark(self.n)
        if mark > self._last_mark or now - self._last_time >= self.every_seconds:
            self._line()
            self._last_mark, self._last_time = mark, now

    def _line(self) -> None:
        pct = 100.0 * self.n / self.total if self.total else 100.0
        extra = "  ".join(f"{k} {v}" for k, v in self._figures.items())
        print(f"{self.name}: {self.n}/{self.total} episodes ({pct:.0f}%)  {extra}".rstrip(), file=self.stream)
        self.stream.flush()
        self._printed = self.n

    def close(self) -> None:
        """End the bar, or write the last plain line."""
        if self.bar is not None:
            self.bar.close()
        elif self.n != self._printed:
            self._line()


__all__ = ["Progress"]
