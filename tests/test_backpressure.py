"""Recorder back-pressure with explicit sample indices and wall times: the window, the
release at half the window, the give-up after the timeout."""

from __future__ import annotations

from epw_plant.backpressure import RecorderWindow


def test_off_never_holds() -> None:
    w = RecorderWindow(0, 1.0)
    assert not any(w.hold(k, 0.0) for k in range(10_000))
    assert not w.expired(1e6)
    assert w.unwatched == 0


def test_holds_beyond_the_window_and_releases_at_half() -> None:
    w2 = RecorderWindow(10, 5.0)
    # nothing recorded yet (-1): sample 9 is 10 ahead, sample 10 is 11
    assert [w2.hold(k, 0.0) for k in (8, 9, 10)] == [False, False, True]
    assert w2.blocked and w2.t_blocked == 0.0
    assert not w2.progress(2, 10)  # 8 ahead: still more than half the window
    assert w2.blocked
    assert w2.progress(5, 10)  # 5 ahead: the held state goes out
    assert not w2.blocked
    assert not w2.progress(9, 10)  # nothing held: nothing to send
    assert w2.recorded_k == 9
    assert w2.progress(3, 10) is False and w2.recorded_k == 9  # progress never goes back


def test_gives_up_after_the_timeout() -> None:
    w = RecorderWindow(10, 5.0)
    assert w.hold(10, 100.0)
    assert not w.expired(104.9)
    assert not w.expired(105.0)  # strictly beyond the timeout
    assert w.expired(105.01)
    assert w.lost and not w.blocked and w.window == 0
    assert w.unwatched == 1  # the held sample goes out unwatched
    assert not w.expired(200.0)  # once
    assert not w.hold(11, 200.0) and not w.hold(500, 200.0)  # never holds again
    assert w.unwatched == 3


def test_a_new_hold_restarts_the_timeout() -> None:
    w = RecorderWindow(4, 1.0)
    assert w.hold(4, 0.0)
    assert w.progress(2, 4)
    assert w.hold(7, 0.9)  # behind again later
    assert not w.expired(1.5)  # 0.6 s into this hold, not 1.5 s
    assert w.expired(1.95)
