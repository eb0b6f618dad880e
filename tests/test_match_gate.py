"""The replay's start-up gate (pure): when publishers may send, when it gives up, what it says.

No rclpy: the tests feed counts as the player would from the ROS graph.
"""

from __future__ import annotations

import pytest

from epw_replay.match_gate import GateError, MatchGate

A, B = "/a", "/b"


def feed(gate: MatchGate, now: float, **counts: tuple[int, int]) -> None:
    """counts: a=(matched, in_graph), b=..."""
    for name, (matched, in_graph) in counts.items():
        gate.observe("/" + name, now, matched, in_graph)


def test_an_empty_graph_is_not_trusted_before_the_discovery_window():
    gate = MatchGate([A, B], timeout=10.0, discovery=3.0, settle=0.1)
    for now in (0.0, 1.0, 2.99):
        feed(gate, now, a=(0, 0), b=(0, 0))
        assert gate.decide(now) is None
    feed(gate, 3.0, a=(0, 0), b=(0, 0))
    res = gate.decide(3.0)
    assert res is not None and res.opened and res.waited_s == 3.0
    assert not res.timed_out and not res.short_of_minimum


def test_a_subscription_seen_in_the_graph_holds_its_publisher_until_matched():
    gate = MatchGate([A, B], timeout=10.0, discovery=0.5, settle=0.1)
    feed(gate, 0.02, a=(0, 1), b=(1, 1))  # /a visible in the graph, not matched yet
    for now in (0.5, 1.0):
        feed(gate, now, a=(0, 1), b=(1, 1))
        assert gate.decide(now) is None
    feed(gate, 1.2, a=(1, 1), b=(1, 1))
    assert gate.decide(1.2) is None  # counts just changed: settle first
    feed(gate, 1.3, a=(1, 1), b=(1, 1))
    res = gate.decide(1.3)
    assert res is not None and res.opened
    by = {t.topic: t for t in res.topics}
    assert by[A].satisfied_at == 1.2 and by[B].satisfied_at == 0.02
    assert by[A].describe() == ("/a: matched 1 of 1 subscription(s) seen in the graph "
                                "after 1.200 s")


def test_more_matched_than_the_graph_shows_is_satisfied():
    gate = MatchGate([A], discovery=0.0, settle=0.0)
    gate.observe(A, 0.01, 2, 1)
    res = gate.decide(0.01)
    assert res is not None and res.opened


def test_a_late_subscription_unsatisfies_a_topic_again():
    gate = MatchGate([A], timeout=5.0, discovery=1.0, settle=0.1)
    gate.observe(A, 0.1, 1, 1)
    gate.observe(A, 0.9, 1, 2)  # a second participant discovered
    gate.observe(A, 1.5, 1, 2)
    assert gate.decide(1.5) is None
    gate.observe(A, 1.6, 2, 2)
    gate.observe(A, 1.8, 2, 2)
    res = gate.decide(1.8)
    assert res is not None and res.opened and res.topics[0].satisfied_at == 1.6


def test_counts_that_keep_changing_delay_the_start_until_quiet():
    gate = MatchGate([A], timeout=5.0, discovery=0.0, settle=0.1)
    gate.observe(A, 0.00, 0, 0)
    gate.observe(A, 0.05, 1, 1)
    assert gate.decide(0.05) is None
    gate.observe(A, 0.10, 2, 2)
    assert gate.decide(0.149) is None
    assert gate.decide(0.2) is not None


def test_unmatched_topics_time_out_and_are_named():
    gate = MatchGate([A, B], timeout=2.0, discovery=3.0, settle=0.1)
    gate.observe(A, 0.1, 0, 1, incompatible=1)
    gate.observe(B, 0.1, 1, 1)
    assert gate.decide(1.99) is None
    res = gate.decide(2.0)
    assert res is not None and not res.opened and res.waited_s == 2.0
    assert [t.topic for t in res.timed_out] == [A]
    assert not res.short_of_minimum  # no minimum asked: a warning, not a failure
    assert res.timed_out[0].describe() == (
        "/a: matched 0 of 1 subscription(s) seen in the graph; 1 more of another type or "
        "incompatible QoS: timed out")


def test_the_discovery_window_is_cut_to_the_timeout():
    gate = MatchGate([A], timeout=1.0, discovery=3.0, settle=0.1)
    gate.observe(A, 0.0, 0, 0)
    res = gate.decide(1.0)
    assert res is not None and res.opened


def test_min_subscribers_waits_for_that_many_and_reports_who_fell_short():
    gate = MatchGate([A, B], min_subscribers=2, timeout=4.0, discovery=0.0, settle=0.1)
    feed(gate, 0.1, a=(2, 2), b=(1, 1))
    assert gate.decide(1.0) is None
    res = gate.decide(4.0)
    assert res is not None and not res.opened
    assert [t.topic for t in res.short_of_minimum] == [B]
    assert "(at least 2 wanted)" in res.short_of_minimum[0].describe()
    feed(gate, 4.1, a=(2, 2), b=(2, 2))
    later = gate.decide(4.3)
    assert later is not None and later.opened and not later.short_of_minimum


def test_timeout_zero_opens_at_once():
    gate = MatchGate([A], timeout=0.0)
    gate.observe(A, 0.0, 0, 3)
    res = gate.decide(0.0)
    assert res is not None and not res.opened and res.timed_out


@pytest.mark.parametrize(("kwargs", "text"), [
    ({"min_subscribers": -1}, "--wait-for-subscribers=-1: must be an integer >= 0"),
    ({"min_subscribers": 1.5}, "--wait-for-subscribers=1.5: must be an integer"),
    ({"min_subscribers": True}, "--wait-for-subscribers=True"),
    ({"timeout": -0.1}, "--match-timeout=-0.1: must be a finite number >= 0"),
    ({"timeout": float("inf")}, "--match-timeout=inf"),
    ({"discovery": -1.0}, "--discovery=-1.0"),
])
def test_bad_options_name_the_option_and_the_rule(kwargs, text):
    with pytest.raises(GateError) as err:
        MatchGate([A], **kwargs)
    assert text in str(err.value)


def test_an_unknown_topic_is_refused():
    with pytest.raises(GateError, match="not one of"):
        MatchGate([A]).observe(B, 0.0, 0, 0)
