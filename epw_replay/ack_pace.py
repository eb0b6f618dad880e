"""When a replay holds back for its reliable subscribers (pure: fed counts and times, no rclpy).

A reliable DDS writer keeps the last ``depth`` samples for a reader that has not acknowledged
them; a reader that falls ``depth`` samples behind loses the oldest, overwritten in the
writer's history (Fast DDS also stops a reader's acknowledgements once it holds 5000 unread
samples, whatever its depth).  rclpy has no per-message acknowledgement, only
``Publisher.wait_for_all_acked(timeout)``: so the replay waits on it every ``every``
messages of a topic (``every < depth``), but only while a reliable subscription of that topic
is matched.  The writer then never holds more than ``every`` unacknowledged samples: none is
overwritten, and ``--rate`` becomes a maximum (after a wait the schedule is shifted by it, so
the replay never bursts to catch up).

Rule (:class:`AckPacer`): :meth:`~AckPacer.published` counts a topic's messages and says when a
wait is due (every ``every``-th message); the caller checks for a reliable matched subscription,
waits at most ``timeout`` s, and reports it with :meth:`~AckPacer.waited`.  A wait that timed
out (a reader stopped, not just slow) ends the pacing of that topic: the replay goes on at
``--rate`` and the report says so.  ``every = 0`` never waits (``ros2 bag play``'s behaviour).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from epw_core.errors import EpwError
from epw_core.validate import integer, non_negative

__all__ = ["AckPacer", "PaceError", "TopicPace", "every_for", "fast_heartbeats"]

DEFAULT_EVERY = 500
"""The most messages between two waits (when half the writer's depth is more)."""


class PaceError(EpwError):
    """A bad pacing option (names it and the allowed range)."""


def every_for(depth: int, every: int | None) -> int:
    """How many messages between two waits for a writer of ``depth`` (KEEP_LAST; 0 for
    KEEP_ALL): ``every`` if given (0 = never wait; otherwise must be < depth), else
    ``min(depth // 2, DEFAULT_EVERY)``, at least 1."""
    depth = integer("depth", depth, lo=0, error=PaceError)
    if every is None:
        return max(1, min(depth // 2, DEFAULT_EVERY)) if depth else DEFAULT_EVERY
    if depth:
        return integer("--ack-every", every, lo=0, hi=depth - 1, error=PaceError)
    return integer("--ack-every", every, lo=0, error=PaceError)


@dataclass
class TopicPace:
    """One topic's waits."""

    topic: str
    every: int
    count: int = 0
    waits: int = 0
    waited_s: float = 0.0
    longest_s: float = 0.0
    timed_out: bool = False
    """A wait ran into the timeout: the topic is no longer paced."""

    def describe(self, timeout: float) -> str:
        text = (f"{self.topic}: waited {self.waited_s:.3f} s in {self.waits} pause(s) for "
                f"reliable subscribers (every {self.every} messages, longest "
                f"{self.longest_s:.3f} s)")
        if self.timed_out:
            text += (f"; a subscriber did not acknowledge within {timeout:g} s "
                     "(--ack-timeout): no more waits on this topic, it may lose messages")
        return text


class AckPacer:
    """Decides the waits of the topics ``depths`` (published name -> writer depth, 0 for
    KEEP_ALL); ``every``: messages between waits (None: from the depth, see
    :func:`every_for`; 0: never); ``timeout`` (s, > 0 unless ``every`` is 0): one wait's bound."""

    def __init__(self, depths: Mapping[str, int], *, every: int | None = None,
                 timeout: float = 10.0) -> None:
        self.timeout = non_negative("--ack-timeout", timeout, unit="s", error=PaceError)
        self.topics = {t: TopicPace(t, every_for(d, every)) for t, d in depths.items()}
        if self.timeout == 0 and any(p.every for p in self.topics.values()):
            raise PaceError("--ack-timeout=0: must be > 0 s when the replay waits for "
                            "acknowledgements (--ack-every 0 never waits)")

    def published(self, topic: str) -> bool:
        """Count one message of ``topic``; True when a wait is due after it."""
        p = self.topics[topic]
        p.count += 1
        return bool(p.every) and not p.timed_out and p.count % p.every == 0

    def waited(self, topic: str, seconds: float, acked: bool) -> None:
        """One wait of ``seconds`` on ``topic``; ``acked`` False: it ran into the timeout."""
        p = self.topics[topic]
        p.waits += 1
        p.waited_s += seconds
        p.longest_s = max(p.longest_s, seconds)
        if not acked:
            p.timed_out = True

    @property
    def waited_s(self) -> float:
        return sum(p.waited_s for p in self.topics.values())

    @property
    def waits(self) -> int:
        return sum(p.waits for p in self.topics.values())

    def report(self) -> list[str]:
        """One line per topic that waited."""
        return [p.describe(self.timeout) for p in self.topics.values() if p.waits]


HEARTBEAT_NS = 2_000_000
"""The writers' heartbeat period when the replay waits for acknowledgements (2 ms): a reliable
reader acknowledges what it holds in answer to a heartbeat, so a wait ends within a period of
the reader having caught up (with Fast DDS's default, 3 s, the first wait alone took 2-3 s)."""
FAST_DDS_PROFILE = f"""<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="epw_replay_writer" is_default_profile="true">
    <qos><publishMode><kind>SYNCHRONOUS</kind></publishMode></qos>
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>{HEARTBEAT_NS}</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
"""


def fast_heartbeats() -> Path | None:
    """Give this process's DDS writers the short heartbeat (a Fast DDS XML profile through
    FASTRTPS_DEFAULT_PROFILES_FILE; synchronous publication, rmw's default, kept), unless the
    user set a profile file; the file to remove."""
    if os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE"):
        return None
    fd, name = tempfile.mkstemp(prefix="epw_replay_", suffix=".xml")
    with os.fdopen(fd, "w") as f:
        f.write(FAST_DDS_PROFILE)
    os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = name
    return Path(name)
