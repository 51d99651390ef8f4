"""The one Ctrl-C handler: SIGINT raises a flag that loops poll at step boundaries.

Because the flag is only polled at step boundaries, whatever the loops write afterwards (a checkpoint) is
consistent.
"""

from __future__ import annotations

import signal
import sys
import threading
from types import FrameType, TracebackType
from typing import Any


class Interrupt:
    """Context manager that turns SIGINT into a flag while it is active (main thread only; elsewhere inert).

    ``with Interrupt() as stop: ... if stop.hit: ...``; ``stop()`` is the flag as a callable, for loops that
    take a ``should_stop`` function. The previous handler is restored on exit.
    """

    def __init__(self, message: str | None = None) -> None:
        """A flag that is not set; ``message`` is printed to stderr at the first Ctrl-C."""
        self.message = message
        self.hit = False
        self._previous: Any = None

    def __enter__(self) -> Interrupt:
        """Install the handler (main thread only)."""
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._on)
        return self

    def _on(self, signum: int, frame: FrameType | None) -> None:
        if not self.hit and self.message:
            print(self.message, file=sys.stderr)
        self.hit = True

    def __call__(self, *args: Any) -> bool:
        """Whether Ctrl-C was pressed (arguments are ignored, so it fits any ``should_stop`` signature)."""
        return self.hit

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        """Restore the previous SIGINT handler."""
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None


__all__ = ["Interrupt"]
