"""Views: per-sample topics for people and tools (wheel states, currents, odometry, ...) that a
node publishes only while something subscribes to them.

The SIL's nodes act only on ``contract.CONTROL_TOPICS``; every other per-sample topic is a
view of the same sample.  Sending a view nobody reads still costs the publisher a DDS write
per sample (2-3 µs with no reader, 10-15 µs per reader here), so a view goes out only while
its publisher has a matched subscription: a recorder, the live bridge, ``ros2 topic echo``.
The node's bag part records every sample of every view either way.

Which views have readers is looked up every ``every`` samples (a count of matched readers is
a call into the middleware; a reader that joins waits at most that many samples).  Sample
counts, not wall time: the choice is the same in lockstep and real time.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

REFRESH_EVERY = 100  # samples between two looks at the matched readers (0.1 s at 1 kHz)


class ViewSet:
    """``publishers``: (payload index, publisher) of each view; :meth:`due` gives the
    (index, publish) pairs to send at sample ``k``."""

    def __init__(self, publishers: Sequence[tuple[int, Any]],
                 every: int = REFRESH_EVERY) -> None:
        if every < 1:
            raise ValueError(f"every={every!r}: must be >= 1 sample")
        self.publishers = list(publishers)
        self.every = every
        self._next = 0  # sample of the next look
        self._active: list[tuple[int, Callable[[Any], None]]] = []

    def refresh(self) -> None:
        """Look now which views have a matched subscription."""
        self._active = [(i, p.publish) for i, p in self.publishers
                        if p.get_subscription_count() > 0]

    def due(self, k: int) -> list[tuple[int, Callable[[Any], None]]]:
        """The views to publish at sample ``k`` (looked up again every ``every`` samples,
        and whenever ``k`` moved back, as after a restart)."""
        if k >= self._next or k < self._next - self.every:
            self.refresh()
            self._next = k + self.every
        return self._active

    @property
    def active_count(self) -> int:
        """Views with a reader at the last look."""
        return len(self._active)
