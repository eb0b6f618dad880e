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


class RoundTrips:
    """Wall time from publishing a sample's state to holding both of its commands (s): the
    plant-controller round trip a real-time step must fit in.  Keeps every value (8 bytes a
    sample) so the percentiles are exact."""

    def __init__(self) -> None:
        self.values: list[float] = []
        self._sent_k = -1
        self._sent_t = 0.0

    def sent(self, k: int, now: float) -> None:
        """The state of sample ``k`` went out at ``now`` (s)."""
        self._sent_k, self._sent_t = k, now

    def answered(self, k: int, now: float) -> None:
        """Both commands of sample ``k`` are in at ``now`` (s).  Sample 0's round trip is
        the graph's start-up, not the loop's: not counted."""
        if k == self._sent_k and k > 0:
            self.values.append(now - self._sent_t)
            self._sent_k = -1

    def p99(self) -> float:
        """The 99th percentile of the last 1000 round trips (s; 0 before any)."""
        v = sorted(self.values[-1000:])
        return v[min(len(v) - 1, int(0.99 * len(v)))] if v else 0.0

    def summary(self) -> dict[str, float]:
        """Count and the 50th, 99th, 99.9th percentiles and maximum (s)."""
        v = sorted(self.values)
        if not v:
            return {"count": 0}

        def q(p: float) -> float:
            return v[min(len(v) - 1, int(p * len(v)))]
        return {"count": len(v), "p50": q(0.5), "p99": q(0.99), "p999": q(0.999),
                "max": v[-1]}


HEALTH_WINDOW = 1000  # samples the real-time health looks back over (1 s at Ts = 1 ms)
HEALTH_THRESHOLD = 0.01  # share of late + missed samples in that window that is "not holding"
HEALTH_EVERY = 100  # samples between two looks


class RealTimeHealth:
    """Whether real time holds: the share of late + missed samples over the last ``window``
    samples, looked at every ``every`` samples.  :meth:`update` returns a warning the first
    time the share passes ``threshold`` (once per run); :attr:`behind` says whether it is
    above the threshold at the last look (for ``/diagnostics``)."""

    def __init__(self, rtf: float, window: int = HEALTH_WINDOW,
                 threshold: float = HEALTH_THRESHOLD, every: int = HEALTH_EVERY) -> None:
        if not (0 < threshold < 1 and every >= 1 and window >= every):
            raise ValueError(f"threshold={threshold!r} must be in (0, 1), every={every!r} "
                             f">= 1, window={window!r} >= every")
        self.rtf = rtf
        self.window, self.threshold, self.every = window, threshold, every
        self.share = 0.0  # at the last look
        self.behind = False
        self.warned = False
        self._marks: list[tuple[int, int]] = []  # (sample, lost so far) at each look

    def update(self, k: int, lost: int) -> str | None:
        """At sample ``k`` with ``lost`` late + missed samples since the start: the warning to
        log (once), else None.  Call every sample; it looks every ``every`` samples."""
        if k % self.every:
            return None
        marks = self._marks
        marks.append((k, lost))
        while len(marks) > 1 and k - marks[0][0] > self.window:
            marks.pop(0)
        k0, lost0 = marks[0]
        if k == k0:
            return None
        self.share = (lost - lost0) / (k - k0)
        self.behind = self.share > self.threshold
        if not self.behind or self.warned:
            return None
        self.warned = True
        slower = max(0.1, round(self.rtf / 2, 2))
        return (f"real time is not holding: {lost - lost0} of the last {k - k0} samples "
                f"({100 * self.share:.1f} %) had a late or missing command (threshold "
                f"{100 * self.threshold:g} %); the drive holds the last command meanwhile and "
                f"stops the chair if the gap passes its command timeout. This machine cannot "
                f"keep the loop at rtf {self.rtf:g}: run slower (--rtf {slower:g}), or "
                "close what else runs on its CPUs")
