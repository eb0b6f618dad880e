"""Which ``/epw/drive/cmd_voltage`` messages the plant accepts: the commander's tags must
verify and the stamp must be the current sample's; everything else is refused and counted.

Refusals are counted in the drive's :class:`epw_plant.drive.Counters` and returned as
``(key, text)``: a throttling key per problem, and the warning to log.  Inputs are
decoded values and sample indices (no rclpy); the watchdog's own checks of the value (finite,
within ``v_fault``) stay with :class:`epw_plant.drive.DriveSupervisor`.
"""

from __future__ import annotations

from epw_msgs_py.auth import CommandAuth
from epw_plant.drive import Counters

Refusal = tuple[str, str]
"""(throttling key, warning text) of a refused command."""


class CommandGate:
    """Accepts the command of the current sample from the commander.

    ``topic`` names the command topic in the warnings; in real time (``realtime``) a
    command for a past sample is *late*, in lockstep *stale*.  Each count is per command
    message (both motors)."""

    def __init__(self, counters: Counters, auth: CommandAuth | None, ts_ns: int,
                 topic: str, realtime: bool) -> None:
        self.n = counters
        self.auth = auth
        self.ts_ns = ts_ns
        self.topic = topic
        self.realtime = realtime

    def malformed(self, err: Exception) -> Refusal:
        """Count a message that could not be decoded (``err`` says why)."""
        n = self.n
        n.malformed += 1
        return ("bad", f"{self.topic}: message rejected ({err}); malformed commands: "
                f"{n.malformed}")

    def check(self, k: int, stamp: int, v_d: tuple[float, float], v_q: tuple[float, float],
              tags: tuple[float, float]) -> Refusal | None:
        """None if the command (``stamp`` ns; (right, left) ``v_d``, ``v_q``, ``tags``) is
        the commander's for sample ``k``; otherwise count and return why not.  Both motors'
        tags must verify: a message with one forged half is refused whole."""
        n = self.n
        topic = self.topic
        auth = self.auth
        if auth is not None and not (auth.verify(0, stamp, v_d[0], v_q[0], tags[0])
                                     and auth.verify(1, stamp, v_d[1], v_q[1], tags[1])):
            n.refused += 1
            return ("auth", f"{topic}: command refused: not from the commander (its tag "
                    f"does not verify); refused commands: {n.refused}")
        expected = k * self.ts_ns
        if stamp == expected:
            return None
        if stamp < expected and self.realtime:
            n.late += 1
            return ("late", f"{topic}: command for t={stamp * 1e-9:.6f} s came after its "
                    f"deadline (late commands: {n.late})")
        what = "stale" if stamp < expected else "future"
        setattr(n, what, getattr(n, what) + 1)
        return (what, f"{topic}: message rejected: {what} stamp t={stamp * 1e-9:.9f} s, "
                f"expected the current sample t={expected * 1e-9:.9f} s")
