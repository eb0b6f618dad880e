"""When a replay's new publishers may send their first message (pure: fed counts, no rclpy).

A publisher created beside subscriptions that already exist loses what it publishes before DDS
has matched them: a volatile reader never gets a sample written before its match.  The ROS
graph (``get_subscriptions_info_by_topic``) shows a subscription once its participant is
discovered, within 1.5 ms of the match (measured here on Fast DDS); the long part is discovery
itself.  A running participant that missed the new one's first announcements is heard from only
at its next periodic announcement (Fast DDS: every 3 s by default).  Measured on this VM, an
outside subscriber spun for 1 s, then 10 replay start-ups: 6 discovered it after 20-45 ms, 4
after 1.2-2.4 s.  So the graph is trusted only after a discovery window.

Rule: :meth:`MatchGate.observe` gets, per topic, the publisher's matched count, the graph's
subscriptions that can match it (same type, compatible QoS) and those that cannot; then
:meth:`MatchGate.decide` at ``now`` (s since the publishers were created) says:

- a topic is *satisfied* when ``matched >= max(in_graph, min_subscribers)``;
- the gate *opens* when every topic is satisfied, ``now >= min(discovery, timeout)`` and no
  count has changed for ``settle`` s (one participant's endpoints arrive in a burst, and the
  matched count is the writer's side only: the reader's side of the match follows);
- it *gives up* at ``now >= timeout``: the unsatisfied topics are reported as timed out.

``timeout = 0`` opens at once (no wait: the behaviour before this gate).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from epw_core.errors import EpwError
from epw_core.validate import integer, non_negative

__all__ = ["MatchGate", "TopicMatch", "GateResult", "GateError"]


class GateError(EpwError):
    """A bad option of the gate (names it and the allowed range)."""


@dataclass(frozen=True)
class TopicMatch:
    """One publisher's state when the gate decided."""

    topic: str
    matched: int
    """Subscriptions the publisher has matched."""
    in_graph: int
    """Subscriptions the graph shows that can match (same type, compatible QoS)."""
    incompatible: int
    """Subscriptions the graph shows that never will (other type or incompatible QoS)."""
    required: int
    """``max(in_graph, min_subscribers)``."""
    satisfied_at: float | None
    """Seconds after the start when it last became satisfied; None: not satisfied."""
    min_subscribers: int = 0

    @property
    def satisfied(self) -> bool:
        return self.satisfied_at is not None

    @property
    def short_of_minimum(self) -> bool:
        """Fewer matched subscriptions than ``--wait-for-subscribers`` asks for."""
        return self.matched < self.min_subscribers

    def describe(self) -> str:
        """One log line: what matched, after how long, or that it timed out."""
        what = f"matched {self.matched} of {self.in_graph} subscription(s) seen in the graph"
        if self.min_subscribers:
            what += f" (at least {self.min_subscribers} wanted)"
        if self.incompatible:
            what += f"; {self.incompatible} more of another type or incompatible QoS"
        if self.satisfied_at is None:
            return f"{self.topic}: {what}: timed out"
        return f"{self.topic}: {what} after {self.satisfied_at:.3f} s"


@dataclass(frozen=True)
class GateResult:
    """What :meth:`MatchGate.decide` concluded."""

    opened: bool
    """True: every topic satisfied; False: gave up at the timeout."""
    waited_s: float
    topics: tuple[TopicMatch, ...]

    @property
    def timed_out(self) -> tuple[TopicMatch, ...]:
        return tuple(t for t in self.topics if not t.satisfied)

    @property
    def short_of_minimum(self) -> tuple[TopicMatch, ...]:
        return tuple(t for t in self.topics if t.short_of_minimum)


class MatchGate:
    """Decides when the publishers of ``topics`` are ready (see the module doc).

    ``min_subscribers`` (>= 0): each publisher must also have at least that many matched
    subscriptions; ``timeout`` (s, >= 0): give up after it; ``discovery`` (s, >= 0): watch the
    graph at least that long before trusting it; ``settle`` (s, >= 0): counts unchanged that
    long.
    """

    def __init__(self, topics: Iterable[str], *, min_subscribers: int = 0,
                 timeout: float = 10.0, discovery: float = 3.0, settle: float = 0.1) -> None:
        self.topics = list(dict.fromkeys(topics))
        self.min_subscribers = integer("--wait-for-subscribers", min_subscribers, lo=0,
                                       error=GateError)
        self.timeout = non_negative("--match-timeout", timeout, unit="s", error=GateError)
        self.discovery = non_negative("--discovery", discovery, unit="s", error=GateError)
        self.settle = non_negative("settle", settle, unit="s", error=GateError)
        self._counts: dict[str, tuple[int, int, int]] = {t: (0, 0, 0) for t in self.topics}
        self._since: dict[str, float | None] = {t: None for t in self.topics}
        self._changed_at = 0.0
        self._now = 0.0

    def observe(self, topic: str, now: float, matched: int, in_graph: int,
                incompatible: int = 0) -> None:
        """Counts of ``topic``'s publisher at ``now`` (s since the publishers were created)."""
        if topic not in self._counts:
            raise GateError(f"topic {topic!r}: not one of the gate's {self.topics}")
        counts = (matched, in_graph, incompatible)
        if counts != self._counts[topic]:
            self._counts[topic] = counts
            self._changed_at = now
        self._now = max(self._now, now)
        ok = matched >= max(in_graph, self.min_subscribers)
        if not ok:
            self._since[topic] = None
        elif self._since[topic] is None:
            self._since[topic] = now

    def decide(self, now: float) -> GateResult | None:
        """The result once the gate opens or gives up at ``now``; None: keep waiting."""
        all_ok = all(s is not None for s in self._since.values())
        window = min(self.discovery, self.timeout)
        quiet = now - self._changed_at >= min(self.settle, self.timeout)
        if all_ok and now >= window and quiet:
            return self.result(now)
        if now >= self.timeout:
            return self.result(now)
        return None

    def result(self, now: float) -> GateResult:
        """The state at ``now`` as a result (``opened``: every topic satisfied)."""
        opened = all(s is not None for s in self._since.values())
        topics = []
        for t in self.topics:
            m, g, bad = self._counts[t]
            topics.append(TopicMatch(t, m, g, bad, max(g, self.min_subscribers), self._since[t],
                                     self.min_subscribers))
        return GateResult(opened, now, tuple(topics))
