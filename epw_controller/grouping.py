"""The controller's inputs grouped by header stamp: ``wheel_states``, both currents and the
reference of one sample make one complete sample.

Samples are taken in order (``k`` is the next one awaited).  Until the first sample is taken
(joining a running SIL) inputs of any stamp are accepted; from then on an input is refused
when it is older than the awaited sample (stale), more than ``window`` samples ahead
(future), off the sample grid, or a second message for the same stamp (a redelivery, or a
different message: another publisher).  Stamps in ns, decoded messages as given (their first
element is the stamp); no rclpy.
"""

from __future__ import annotations

from typing import Any

WHEEL_STATES_INPUT = 0  # input index of /epw/wheel_states (its stamp tells the plant's sample)

Refusal = tuple[str, str]
"""(throttling key, warning text) of a refused input."""


class StampGrouping:
    """Collects the ``len(topics)`` inputs of each stamp; ``topics`` name them in warnings."""

    def __init__(self, ts_ns: int, window: int, topics: tuple[str, ...]) -> None:
        self.ts_ns = ts_ns
        self.window_ns = window * ts_ns
        self.topics = topics
        self.k = 0  # next sample to compute
        self.joined = False  # a sample was taken: stale inputs are refused from now on
        self.newest_state = -1  # newest wheel_states stamp accepted (ns)
        self.pending: dict[int, list[Any]] = {}  # stamp -> one decoded message per input

    def add(self, i: int, msg: Any) -> tuple[Refusal | None, list[Any] | None]:
        """Offer the decoded message of input ``i``: (why it is refused, None), or (None,
        the complete sample) once all inputs of its stamp are there, else (None, None)."""
        stamp = msg[0]
        topic = self.topics[i]
        if stamp % self.ts_ns:
            return (f"grid{i}", f"{topic}: message rejected: stamp t={stamp * 1e-9:.9f} s "
                    f"is not on the {self.ts_ns} ns sample grid"), None
        expected = self.k * self.ts_ns
        if self.joined and stamp < expected:
            return (f"stale{i}", f"{topic}: message rejected: stale stamp "
                    f"t={stamp * 1e-9:.6f} s, awaiting t={expected * 1e-9:.6f} s"), None
        if self.joined and stamp > expected + self.window_ns:
            # (not while joining: a controller that waited long for its subscribers must
            # still take the plant's newest sample, however far it is from t = 0)
            return (f"future{i}", f"{topic}: message rejected: future stamp "
                    f"t={stamp * 1e-9:.6f} s, awaiting t={expected * 1e-9:.6f} s"), None
        slot = self.pending.get(stamp)
        if slot is None:
            slot = self.pending[stamp] = [None] * len(self.topics)
        elif slot[i] is not None:
            if slot[i] != msg:  # not a redelivery: another node publishes this input
                return (f"conflict{i}", f"{topic}: a different message for "
                        f"t={stamp * 1e-9:.6f} s: another publisher sends this input "
                        "(its tags verify, or there is no key); keeping the first"), None
            return (f"dup{i}", f"{topic}: second message for t={stamp * 1e-9:.6f} s "
                    "ignored (keeping the first)"), None
        slot[i] = msg
        if i == WHEEL_STATES_INPUT and stamp > self.newest_state:
            self.newest_state = stamp
        return None, (slot if None not in slot else None)

    def complete(self, stamp: int) -> list[Any] | None:
        """The complete sample of ``stamp`` if it is still pending (not yet taken or
        passed by a newer one)."""
        slot = self.pending.get(stamp)
        return slot if slot is not None and None not in slot else None

    def take(self, stamp: int) -> tuple[range, bool]:
        """Take the complete sample of ``stamp`` (the law runs on it): drop it and every
        older pending one.  Returns the samples skipped since the last one taken (never
        completed) and whether the plant is ahead (a newer wheel state is there already:
        a command for this sample would come too late)."""
        k = stamp // self.ts_ns
        skipped = range(self.k, k) if self.k else range(0)
        self.k = k + 1
        self.joined = True
        pending = self.pending
        for s in [s for s in pending if s <= stamp]:
            del pending[s]
        return skipped, stamp < self.newest_state
