"""Recorder back-pressure of the lockstep plant: stay at most ``window`` samples ahead of the
recorder's acknowledged progress, wait at most ``timeout`` s of wall time for a recorder that
stopped, then go on without it and count the samples it did not watch.

Sample indices and wall times (s, monotonic) are explicit inputs: no clock, no rclpy.
"""

from __future__ import annotations


class RecorderWindow:
    """The acknowledgement window; ``window == 0`` is off (nothing is ever held)."""

    def __init__(self, window: int, timeout: float) -> None:
        self.window = window
        self.timeout = timeout
        self.recorded_k = -1  # recorder's progress (sample index)
        self.blocked = False  # a sample's state is held until the recorder catches up
        self.t_blocked = 0.0  # when the hold began (s)
        self.lost = False  # the recorder was given up
        self.unwatched = 0  # samples published after the recorder was given up

    def hold(self, k: int, now: float) -> bool:
        """Whether the state of sample ``k`` must wait for the recorder (True: publish it on
        :meth:`progress` or :meth:`expired`); False: publish it now."""
        if self.window and k - self.recorded_k > self.window:
            self.blocked = True
            self.t_blocked = now
            return True
        if self.lost:
            self.unwatched += 1
        return False

    def progress(self, recorded_k: int, k: int) -> bool:
        """The recorder has sample ``recorded_k``; True: the held state of sample ``k`` may
        go out now (the recorder is back within half the window)."""
        self.recorded_k = max(self.recorded_k, recorded_k)
        if self.blocked and k - self.recorded_k <= self.window // 2:
            self.blocked = False
            return True
        return False

    def expired(self, now: float) -> bool:
        """True once a hold has lasted beyond ``timeout``: the recorder is given up, the
        window switched off, and the held state (counted unwatched) must go out now."""
        if not (self.blocked and now - self.t_blocked > self.timeout):
            return False
        self.lost = True
        self.blocked = False
        self.window = 0
        self.unwatched += 1
        return True
