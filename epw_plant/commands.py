"""Which ``cmd_voltage`` messages the plant accepts: the commander's tag must verify and the
stamp must be the current sample's; everything else is refused and counted.

Refusals are counted in the drive's :class:`epw_plant.drive.Counters` and returned as
``(key, text)``: a throttling key per problem and side, and the warning to log.  Inputs are
decoded values and sample indices (no rclpy); the watchdog's own checks of the value (finite,
within ``v_fault``) stay with :class:`epw_plant.drive.DriveSupervisor`.
"""

from __future__ import annotations

from epw_msgs_py.auth import CommandAuth
from epw_plant.drive import Counters

Refusal = tuple[str, str]
"""(throttling key, warning text) of a refused command."""


class CommandGate:
    """Accepts the commands of the current sample from the commander.

    ``topics`` are the (right, left) command topics (for the warnings); in real time
    (``realtime``) a command for a past sample is *late*, in lockstep *stale*."""

    def __init__(self, counters: Counters, auth: CommandAuth | None, ts_ns: int,
                 topics: tuple[str, str], realtime: bool) -> None:
        self.n = counters
        self.auth = auth
        self.ts_ns = ts_ns
        self.topics = topics
        self.realtime = realtime

    def malformed(self, side: int, err: Exception) -> Refusal:
        """Count a message that could not be decoded (``err`` says why)."""
        n = self.n
        n.malformed += 1
        return (f"bad{side}", f"{self.topics[side]}: message rejected ({err}); malformed "
                f"commands: {n.malformed}")

    def check(self, side: int, k: int, stamp: int, v_d: float, v_q: float,
              tag: float) -> Refusal | None:
        """None if the command (``stamp`` ns) of ``side`` (right = 0, left = 1) is the
        commander's for sample ``k``; otherwise count and return why not."""
        n = self.n
        topic = self.topics[side]
        if self.auth is not None and not self.auth.verify(side, stamp, v_d, v_q, tag):
            n.refused += 1
            return (f"auth{side}", f"{topic}: command refused: not from the commander (its "
                    f"tag does not verify); refused commands: {n.refused}")
        expected = k * self.ts_ns
        if stamp == expected:
            return None
        if stamp < expected and self.realtime:
            n.late += 1
            return (f"late{side}", f"{topic}: command for t={stamp * 1e-9:.6f} s came after "
                    f"its deadline (late commands: {n.late})")
        what = "stale" if stamp < expected else "future"
        setattr(n, what, getattr(n, what) + 1)
        return (f"{what}{side}", f"{topic}: message rejected: {what} stamp "
                f"t={stamp * 1e-9:.9f} s, expected the current sample "
                f"t={expected * 1e-9:.9f} s")
