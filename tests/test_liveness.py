"""The plant's peer liveness with explicit wall times: the reference probe, a lost peer, the
probe's history, the real-time start-up timeout, who is missing."""

from __future__ import annotations

from epw_plant.liveness import PROBE_QUIET, PeerWatch

TS_NS = 1_000_000


def watch(stepped: bool = True) -> PeerWatch:
    """Started at 100 s; ``stepped``: sample 0 is done (start-up over)."""
    w = PeerWatch(peer_timeout=5.0, startup_timeout=20.0)
    w.start(100.0)
    if stepped:
        w.stepped(100.0)
    return w


def test_probe_at_half_the_timeout_once() -> None:
    w = watch()
    assert not w.wants_probe(102.5)
    assert w.wants_probe(102.6)
    assert not w.wants_probe(103.0)
    assert w.probing


def test_progress_keeps_the_peer_alive() -> None:
    w = watch()
    for i in range(1, 10):
        w.stepped(100.0 + 4.0 * i)
        assert not w.peer_lost(100.0 + 4.0 * i + 4.9, 0)
    assert w.peer_lost(w.t_progress + 5.1, 0)


def test_lost_when_the_probe_matched_a_writer_and_got_nothing() -> None:
    w = watch()
    assert w.wants_probe(103.0)
    w.probe_matched(103.2)  # a killed writer is still known to DDS: it matches, sends nothing
    assert not w.peer_lost(105.0, 7 * TS_NS)
    assert w.peer_lost(105.01, 7 * TS_NS)
    assert w.missing({"epw_controller"}, frozenset(), True, 7 * TS_NS).startswith(
        "reference node lost (references seen: none)")


def test_a_probe_that_matched_no_writer_yet_says_nothing() -> None:
    """(a loaded machine: the new reader's discovery takes seconds) the watch waits up to two
    timeouts, then names the controller, not the reference node it could not hear"""
    w = watch()
    assert w.wants_probe(103.0)
    assert not w.peer_lost(105.01, 7 * TS_NS)
    assert not w.peer_lost(109.99, 7 * TS_NS)
    assert w.peer_lost(110.0, 7 * TS_NS)
    assert w.missing({"epw_controller"}, frozenset(), True, 7 * TS_NS).startswith(
        "controller epw_controller sent no valid command")
    w.probe_matched(104.0)  # matched later, still nothing: the writer is dead
    assert w.peer_lost(105.01, 7 * TS_NS)
    assert w.missing({"epw_controller"}, frozenset(), True, 7 * TS_NS).startswith(
        "reference node lost")


def test_waits_while_the_probe_streams_history() -> None:
    w = watch()
    w.wants_probe(103.0)
    k_ns = 500 * TS_NS
    w.reference(100 * TS_NS, 105.05)  # old references still arriving
    assert not w.peer_lost(105.1, k_ns)
    w.reference(200 * TS_NS, 105.2)
    assert not w.peer_lost(105.2 + PROBE_QUIET - 0.01, k_ns)
    assert w.peer_lost(105.2 + PROBE_QUIET, k_ns)  # quiet: the history is read
    w.reference(300 * TS_NS, 109.99)
    assert w.peer_lost(110.0, k_ns)  # two timeouts in all at most


def test_reference_up_to_date_means_the_controller_is_silent() -> None:
    w = watch()
    w.wants_probe(103.0)
    w.reference(500 * TS_NS, 105.05)
    assert w.peer_lost(105.1, 500 * TS_NS)
    assert w.missing({"epw_controller"}, frozenset(), True, 500 * TS_NS).startswith(
        "controller epw_controller sent no valid command")


def test_malformed_reference_is_only_a_sign_of_life() -> None:
    w = watch()
    w.reference(None, 104.0)
    assert w.ref_seen == -1 and w.ref_rx == 104.0


def test_missing_names_the_peer() -> None:
    w = watch()
    mine = frozenset({"my_ctl"})
    assert w.missing(set(), mine, True, 0) == (
        "controller (my_ctl) is gone: no commander publishes cmd_voltage")
    assert "controller (any) is gone" in w.missing(set(), frozenset(), True, 0)
    # an outside publisher of cmd_voltage is not the commander
    assert "is gone" in w.missing({"intruder"}, mine, True, 0)
    text = w.missing({"my_ctl", "intruder"}, mine, False, 7 * TS_NS)
    assert text.startswith("reference node lost (references seen: none)")
    assert "controller my_ctl has no input for t=0.007 s" in text
    w.wants_probe(103.0)
    w.reference(5 * TS_NS, 103.1)
    assert "references seen: up to t=0.005 s" in w.missing({"my_ctl"}, mine, True, 7 * TS_NS)
    assert "sent no valid command" in w.missing({"my_ctl"}, mine, True, 5 * TS_NS)


def test_no_first_command_in_real_time() -> None:
    w = watch(stepped=False)
    assert not w.no_first_command(120.0, armed=False)
    assert w.no_first_command(120.01, armed=False)
    assert not w.no_first_command(500.0, armed=True)


def test_sample_zero_waits_the_startup_timeout() -> None:
    # discovery of reference node -> controller can take a periodic announcement (seconds);
    # before the first step only startup_timeout means the peer is lost
    w = watch(stepped=False)
    assert not w.wants_probe(102.6) and w.timeout == 20.0
    assert not w.peer_lost(119.9, 0)
    assert w.wants_probe(110.1)
    assert w.peer_lost(120.01, 0)  # the probe got nothing
    w.probe_matched(110.5)  # (it had found the reference writer, which sent nothing)
    w.stepped(121.0)
    assert w.timeout == 5.0
    assert not w.peer_lost(126.0, TS_NS)
    assert w.peer_lost(126.01, TS_NS)


def test_a_wait_for_the_first_command_is_reported_every_5_s_until_armed() -> None:
    w = watch(stepped=False)  # started at 100 s
    assert w.first_command_report(104.9, armed=False) is None
    assert w.first_command_report(105.0, armed=False) == 5.0
    assert w.first_command_report(105.1, armed=False) is None  # once per period
    assert w.first_command_report(117.0, armed=False) == 17.0  # a late look: one report
    assert w.first_command_report(119.9, armed=False) is None  # the next at 120 s
    assert w.first_command_report(120.0, armed=True) is None  # armed: nothing to report
    w.stepped(121.0)
    assert w.first_command_report(125.0, armed=False) is None  # running: not a start-up
