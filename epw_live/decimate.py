"""Decimation for the browser, off the 1 kHz path (pure: no rclpy).

The subscription callbacks only store: :meth:`Latest.put` keeps the newest payload of a
topic (a dict assignment), :meth:`Backlog.put` appends a low-rate message (``/diagnostics``)
to a bounded ring.  A timer at :data:`RATE_HZ` takes what changed since its last tick
(:meth:`Latest.take`, :meth:`Backlog.drain`) and builds one frame of JSON from it, so the
cost of decoding and encoding is 30 frames a second whatever the sample rate: sample-and-hold
decimation, the newest value at each tick.  :class:`RtfMeter` turns the ticks' (wall, sim)
times into the real-time factor over a sliding window.
"""

from __future__ import annotations

from collections import deque

from epw_core.validate import integer, positive

RATE_HZ = 30.0
"""Frames per second sent to the browser."""


class Latest:
    """The newest payload of each topic and which topics changed since the last :meth:`take`.

    ``put`` runs in the subscription callbacks (one dict store and one set add); ``take``
    in the timer.  Both run in the bridge's one executor thread, so no lock is needed."""

    __slots__ = ("newest", "changed", "counts")

    def __init__(self) -> None:
        self.newest: dict[str, bytes] = {}
        self.changed: set[str] = set()
        self.counts: dict[str, int] = {}

    def put(self, topic: str, data: bytes) -> None:
        """Keep ``data`` as the newest payload of ``topic``."""
        self.newest[topic] = data
        self.changed.add(topic)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def take(self) -> dict[str, bytes]:
        """``{topic: newest payload}`` of the topics that got a message since the last call."""
        out = {t: self.newest[t] for t in self.changed}
        self.changed.clear()
        return out


class Backlog:
    """The last ``maxlen`` payloads of a low-rate topic (``/diagnostics``: one message per
    node and period), drained by the timer; the oldest are dropped when it is full."""

    def __init__(self, maxlen: int = 64) -> None:
        self.ring: deque[bytes] = deque(maxlen=integer("maxlen", maxlen, lo=1))

    def put(self, data: bytes) -> None:
        self.ring.append(data)

    def drain(self) -> list[bytes]:
        """Every payload since the last call, oldest first."""
        out = list(self.ring)
        self.ring.clear()
        return out


class RtfMeter:
    """Real-time factor = simulated time / wall time over the last ``window_s`` of wall time.

    ``feed(wall_s, sim_s)`` once per tick; :attr:`value` is None until the window holds two
    points with wall time between them, and 0.0 while simulated time stands still."""

    def __init__(self, window_s: float = 2.0) -> None:
        self.window_s = positive("window_s", window_s, unit="s")
        self.points: deque[tuple[float, float]] = deque()

    def feed(self, wall_s: float, sim_s: float) -> float | None:
        pts = self.points
        if pts and sim_s < pts[-1][1]:  # simulated time went back (a replay looped): restart
            pts.clear()
        pts.append((wall_s, sim_s))
        while len(pts) > 2 and wall_s - pts[1][0] >= self.window_s:
            pts.popleft()
        return self.value

    @property
    def value(self) -> float | None:
        pts = self.points
        if len(pts) < 2 or pts[-1][0] <= pts[0][0]:
            return None
        return (pts[-1][1] - pts[0][1]) / (pts[-1][0] - pts[0][0])
