"""A one-line progress bar for long analyses."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """A one-line progress bar on ``stream`` (stderr), redrawn at most 5 times a second."""

    def __init__(self, total: int, label: str, stream: TextIO | None = None) -> None:
        self.total = max(int(total), 1)
        self.label = label
        self.stream = stream or sys.stderr
        self.t0 = time.monotonic()
        self.next = 0.0
        self.done = 0

    def update(self, done: int) -> None:
        """``done`` of the ``total`` messages read."""
        self.done = done
        now = time.monotonic()
        if now < self.next:
            return
        self.next = now + 0.2
        self._draw(now)

    def _draw(self, now: float) -> None:
        frac = min(self.done / self.total, 1.0)
        bar = "#" * int(frac * 30)
        rate = self.done / max(now - self.t0, 1e-9)
        self.stream.write(
            f"\r{self.label[:30]:<30} [{bar:<30}] {frac * 100:5.1f}% "
            f"{self.done}/{self.total} msgs {rate / 1e3:7.1f}k/s"
        )
        self.stream.flush()

    def close(self) -> None:
        """Draw the final state and end the line."""
        self._draw(time.monotonic())
        self.stream.write("\n")
        self.stream.flush()

