"""The plant's real-time stepping schedule: sample k is due at ``t0 + k * period`` (s of a
monotonic clock, ``period = Ts / rtf``).

Times are explicit inputs (``now`` values or a ``clock()`` callable), so the schedule is tested
without a clock or rclpy.  A tick that finds several samples due takes them at once (catch-up,
each step after the first counted as an *overrun*); after ``max_catchup`` steps in one tick the
rest are counted as overrun too and the schedule is re-anchored at the current sample, so a
stalled process does not race through seconds of simulated time.
"""

from __future__ import annotations

from collections.abc import Callable

MAX_CATCHUP = 50  # steps one tick may take before the schedule is re-anchored
IDLE_WAIT = 0.05  # s: the longest wait of the spin loop between two looks at the schedule


class RealTimeSchedule:
    """Deadlines of the samples at ``rtf`` times real time; ``overruns`` counts the steps
    taken more than one period late."""

    def __init__(self, max_catchup: int = MAX_CATCHUP) -> None:
        self.max_catchup = max_catchup
        self.overruns = 0
        self.t0 = 0.0  # when sample 0 was due (s)
        self.period = 0.0  # wall time per sample (s)
        self.rate = 0.0  # samples per second of wall time

    def anchor(self, now: float, k: int, ts: float, rtf: float) -> None:
        """(Re)start the schedule: sample ``k`` is due ``now``, one sample every ``ts / rtf``
        s of wall time (``ts`` the sample period, s)."""
        self.period = ts / rtf
        self.rate = 1.0 / self.period
        self.t0 = now - k * self.period

    def next_due(self, k: int) -> float:
        """When the step that ends sample ``k`` (to ``k + 1``) is due (s)."""
        return self.t0 + (k + 1) * self.period

    def wait(self, now: float, k: int) -> float:
        """How long the spin loop may wait at sample ``k`` before the next step (s, in
        [0, IDLE_WAIT])."""
        return max(0.0, min(IDLE_WAIT, self.next_due(k) - now))

    def tick(self, k: int, clock: Callable[[], float], step: Callable[[], int | None]) -> None:
        """Take the steps due at ``clock()`` from sample ``k``: ``step()`` advances one
        sample and returns the new sample index, or None once the run is over."""
        due = int((clock() - self.t0) * self.rate)
        taken = 0
        while k < due:
            if taken == self.max_catchup:
                self.overruns += due - k
                self.t0 = clock() - k / self.rate
                return
            if taken:
                self.overruns += 1
            nk = step()
            if nk is None:
                return
            k = nk
            taken += 1
