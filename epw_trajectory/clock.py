"""How the reference node follows ``/clock``: which clock values it takes, and which samples
it computes and publishes on each.

A clock is taken when it is on the sample grid, not earlier than the last one taken, within
the run (t <= n Ts) and, unless verified (tagged by the plant), at most ``jump_ns`` ahead of
the last one (the first clock may be anywhere in the run: joining a running SIL), or within
``jump_ns`` after a refused jump (the next clock confirms it: a plant that stalled or a
reader that fell behind; a stray clock far ahead is followed by clocks near the old time).  On clock
t_k the samples up to k + ``lead`` not yet computed are computed in order; those before the
first clock's sample are computed (the generators' state stays exact) but not published.
Stamps in ns; no rclpy.
"""

from __future__ import annotations

Refusal = tuple[str, str]
"""(throttling key, warning text) of a clock that is ignored."""


class ClockFollower:
    """The latest taken clock (``now_ns``, -1 before the first) and the next sample to
    compute (``next``); ``topic`` names the clock in warnings."""

    def __init__(self, ts_ns: int, n: int, lead: int, jump_ns: int, topic: str) -> None:
        self.ts_ns = ts_ns
        self.n = n  # last sample of the run
        self.lead = lead
        self.jump_ns = jump_ns
        self.topic = topic
        self.now_ns = -1
        self.next = 0
        self.first_k = -1  # sample of the first clock taken
        self._jumped = -1  # the last clock refused as a jump, which the next may confirm

    def take(self, now: int, verified: bool = False) -> Refusal | None:
        """Take the clock ``now`` (ns), or say why it is ignored (nothing changes then).
        ``verified``: it carries the plant's tag (``epw_msgs_py.auth``), so it is the plant's
        time however far it jumped (a reader that fell a history depth behind): no jump
        limit."""
        topic = self.topic
        if now % self.ts_ns:
            return ("clock_grid", f"{topic}: t={now * 1e-9:.9f} s is not on the "
                    f"{self.ts_ns} ns sample grid; ignored")
        if now < self.now_ns:
            return ("clock_back", f"{topic}: time went back to t={now * 1e-9:.6f} s (was "
                    f"{self.now_ns * 1e-9:.6f} s); ignored (restart this node for a new run)")
        end = self.n * self.ts_ns
        confirmed = 0 <= now - self._jumped <= self.jump_ns if self._jumped >= 0 else False
        jump = self.jump_ns if self.now_ns >= 0 and not verified and not confirmed else end
        if now > end or now - self.now_ns > jump:
            if now <= end:
                self._jumped = now
            # a forged clock must not carry the node past the samples the plant still needs
            return ("clock_future", f"{topic}: t={now * 1e-9:.6f} s ignored: beyond "
                    + (f"the run's end t={end * 1e-9:g} s" if now > end else
                       f"clock_jump_max ({self.jump_ns * 1e-9:g} s) ahead of "
                       f"t={self.now_ns * 1e-9:.6f} s"))
        self.now_ns = now
        self._jumped = -1
        if self.first_k < 0:
            self.first_k = now // self.ts_ns  # (joining a running SIL: nothing older needed)
        return None

    def due(self) -> range:
        """The samples to compute now (in order; :meth:`publishes` tells which go out);
        they count as computed."""
        if self.now_ns < 0:
            return range(0)
        last = min(self.now_ns // self.ts_ns + self.lead, self.n)
        todo = range(self.next, last + 1)
        self.next = max(self.next, last + 1)
        return todo

    def publishes(self, j: int) -> bool:
        """Whether sample ``j`` is published: samples the clock jumped over are too (after a
        real-time catch-up the controller drops them as stale, but a clock that jumped ahead
        of the plant, forged, must not leave the plant's next samples without a reference);
        only those before the first clock are not."""
        return j >= self.first_k
