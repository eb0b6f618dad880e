"""Views go out only while subscribed, looked up every `every` samples (no rclpy)."""

from __future__ import annotations

import pytest

from epw_nodekit.views import ViewSet


class FakePub:
    def __init__(self, subs: int = 0) -> None:
        self.subs = subs
        self.looks = 0
        self.sent: list[object] = []

    def get_subscription_count(self) -> int:
        self.looks += 1
        return self.subs

    def publish(self, data: object) -> None:
        self.sent.append(data)


def test_only_subscribed_views_are_due_and_looked_up_every_n_samples():
    a, b = FakePub(0), FakePub(1)
    views = ViewSet([(3, a), (5, b)], every=10)
    assert [i for i, _ in views.due(0)] == [5]
    a.subs = 1  # a reader joins: seen at the next look, not before
    for k in range(1, 10):
        assert [i for i, _ in views.due(k)] == [5]
    assert [i for i, _ in views.due(10)] == [3, 5]
    assert a.looks == 2 and b.looks == 2
    b.subs = 0
    assert [i for i, _ in views.due(20)] == [3]
    assert views.active_count == 1


def test_due_publishes_through_the_publisher():
    p = FakePub(2)
    views = ViewSet([(0, p)])
    for _i, publish in views.due(0):
        publish(b"x")
    assert p.sent == [b"x"]


def test_a_sample_index_moved_back_looks_again():
    p = FakePub(0)
    views = ViewSet([(0, p)], every=100)
    views.due(500)
    p.subs = 1
    assert views.due(3) != []  # a restart from an earlier sample: looked up at once


def test_every_must_be_positive():
    with pytest.raises(ValueError, match="every=0"):
        ViewSet([], every=0)
