"""The replay holds back for reliable subscribers: the rule (:mod:`epw_replay.ack_pace`) and
the player driven with fake publishers whose subscriber acknowledges only when asked to wait
(deterministic: a writer of depth D loses exactly what is more than D unacknowledged)."""

from __future__ import annotations

import time
from collections import deque
from types import SimpleNamespace

import pytest
from testdata import write_sample_bag

from epw_msgs_py import contract as c
from epw_replay.ack_pace import DEFAULT_EVERY, AckPacer, PaceError, every_for
from epw_replay.node import Player, ReplayError


def test_every_is_below_the_depth_and_checked():
    assert every_for(1000, None) == DEFAULT_EVERY
    assert every_for(100, None) == 50
    assert every_for(1, None) == 1
    assert every_for(0, None) == DEFAULT_EVERY  # KEEP_ALL
    assert every_for(1000, 0) == 0
    assert every_for(1000, 999) == 999
    with pytest.raises(PaceError, match=r"--ack-every=1000: must be .*999"):
        every_for(1000, 1000)
    with pytest.raises(PaceError, match="--ack-every=-1"):
        every_for(1000, -1)
    with pytest.raises(PaceError, match=r"--ack-timeout=0: must be > 0"):
        AckPacer({"/a": 10}, timeout=0.0)
    AckPacer({"/a": 10}, every=0, timeout=0.0)  # never waits: no bound needed


def test_the_pacer_is_due_every_n_and_stops_after_a_timeout():
    p = AckPacer({"/a": 10, "/b": 1000}, timeout=1.0)
    due = [k for k in range(1, 21) if p.published("/a")]
    assert due == [5, 10, 15, 20]
    p.waited("/a", 0.25, acked=True)
    p.waited("/a", 0.5, acked=True)
    assert (p.waits, p.waited_s, p.topics["/a"].longest_s) == (2, 0.75, 0.5)
    p.waited("/a", 1.0, acked=False)
    assert p.topics["/a"].timed_out
    assert not any(p.published("/a") for _ in range(20))  # no more waits on /a
    assert not any(p.published("/b") for _ in range(DEFAULT_EVERY - 1))
    assert p.published("/b")
    lines = p.report()
    assert len(lines) == 1 and lines[0].startswith("/a: waited 1.750 s in 3 pause(s)")
    assert "did not acknowledge within 1 s" in lines[0]


class FakePub:
    """A reliable writer of history ``depth`` and one subscriber that acknowledges only
    inside ``wait_for_all_acked`` (after ``ack_delay`` s), or never (``acks=False``)."""

    def __init__(self, depth: int, *, acks: bool = True, ack_delay: float = 0.0) -> None:
        self.unacked: deque[bytes] = deque()
        self.depth = depth
        self.acks = acks
        self.ack_delay = ack_delay
        self.delivered: list[bytes] = []
        self.lost = 0
        self.waits = 0

    def publish(self, data: bytes) -> None:
        self.unacked.append(bytes(data))
        if len(self.unacked) > self.depth:  # KEEP_LAST: the oldest is overwritten
            self.unacked.popleft()
            self.lost += 1

    def get_subscription_count(self) -> int:
        return 1

    def wait_for_all_acked(self, timeout) -> bool:
        self.waits += 1
        if not self.acks:
            time.sleep(min(timeout.nanoseconds * 1e-9, 0.1))
            return False
        if self.ack_delay:
            time.sleep(self.ack_delay)
        self.delivered.extend(self.unacked)
        self.unacked.clear()
        return True


class FakeNode:
    def __init__(self, reliable: bool) -> None:
        from rclpy.qos import ReliabilityPolicy

        r = ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT
        self.infos = [SimpleNamespace(qos_profile=SimpleNamespace(reliability=r))]

    def get_subscriptions_info_by_topic(self, topic: str):
        return self.infos


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    d = tmp_path_factory.mktemp("pace") / "bag"
    write_sample_bag(d, steps=400)  # 400 messages a topic over 0.4 s of bag time
    return d


def play(bag, pub: FakePub, *, reliable: bool = True, **kw):
    with Player(bag, rate=20.0, topics=[c.WHEEL_STATES], **kw) as player:
        player._pubs = {c.WHEEL_STATES: pub}
        player._node = FakeNode(reliable)
        return player.play()


def test_a_reliable_subscriber_loses_nothing_and_the_waits_are_reported(bag):
    pub = FakePub(depth=100, ack_delay=0.01)
    stats = play(bag, pub, ack_every=40)
    assert pub.lost == 0
    assert len(pub.delivered) == stats.published[c.WHEEL_STATES] == 400
    pace = stats.pacer.topics[c.WHEEL_STATES]
    assert pace.waits == 10 and not pace.timed_out
    assert 0.1 <= stats.ack_wait_s < 1.0
    # the schedule is shifted by the waits: the pace (0.4 s / 20) is a maximum
    assert stats.wall_s >= 0.4 / 20 + stats.ack_wait_s


def test_without_the_waits_the_writer_history_overwrites(bag):
    pub = FakePub(depth=100)
    stats = play(bag, pub, ack_every=0)
    assert pub.lost == 400 - 100  # what ros2 bag play does to a subscriber that never keeps up
    assert stats.ack_wait_s == 0.0 and stats.pacer.waits == 0


def test_no_wait_without_a_reliable_subscriber(bag):
    pub = FakePub(depth=100)
    stats = play(bag, pub, reliable=False, ack_every=40)
    assert stats.pacer.waits == 0 and pub.waits == 1  # (only the end's drain)


def test_a_subscriber_that_never_acknowledges_is_waited_for_once(bag):
    pub = FakePub(depth=100, acks=False)
    stats = play(bag, pub, ack_every=40, ack_timeout=0.2)
    pace = stats.pacer.topics[c.WHEEL_STATES]
    assert pace.waits == 1 and pace.timed_out
    assert 0.2 <= pace.waited_s < 1.0
    assert stats.published[c.WHEEL_STATES] == 400


def test_bad_pacing_options_are_refused_before_playing(bag):
    with pytest.raises(ReplayError, match=r"--ack-every=1000: must be an integer .*999"):
        Player(bag, topics=[c.WHEEL_STATES], ack_every=1000)
    with pytest.raises(ReplayError, match=r"--ack-timeout=-1"):
        Player(bag, topics=[c.WHEEL_STATES], ack_timeout=-1.0)
