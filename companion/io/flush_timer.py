"""A flush deadline for the buffered run logs (ticks.csv, mavlink.tlog), written once for both.

The first write after a flush arms a timer on the running event loop ``every_s`` of wall time
ahead, so rows are flushed even when writes stop (a silent link) and a write costs one test.
Without a running loop (a synchronous user) the wall clock is read on every write instead.
"""

from __future__ import annotations

import asyncio
import time
from typing import Callable


class FlushTimer:
    """Calls ``flush`` at most ``every_s`` (s, wall clock) after the first unflushed write."""

    def __init__(self, flush: Callable[[], None], every_s: float) -> None:
        self._flush = flush
        self.every_s = every_s
        self._last_flush = time.monotonic()
        self._timer: asyncio.TimerHandle | None = None

    def wrote(self) -> None:
        """After a write: arm the timer if it is not armed (without a loop: flush if the deadline passed)."""
        if self._timer is not None:
            return
        try:
            self._timer = asyncio.get_running_loop().call_later(self.every_s, self._fire)
        except RuntimeError:  # no event loop: judged on every write
            if time.monotonic() - self._last_flush >= self.every_s:
                self._flush()

    def _fire(self) -> None:
        self._timer = None
        self._flush()

    def flushed(self) -> None:
        """The owner flushed: the next deadline counts from now."""
        self._last_flush = time.monotonic()

    def cancel(self) -> None:
        """Disarm (on close)."""
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
