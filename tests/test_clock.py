"""The reference node's clock following with explicit clock sequences: grid, going back,
forged jumps, the run's end, joining, lead and catch-up."""

from __future__ import annotations

from epw_trajectory.clock import ClockFollower

TS = 1_000_000  # ns


def follower(n: int = 1000, lead: int = 5, jump: int = 100 * TS) -> ClockFollower:
    return ClockFollower(TS, n, lead, jump, "/clock")


def published(f: ClockFollower) -> list[int]:
    return [j for j in f.due() if f.publishes(j)]


def test_first_clock_publishes_lead_samples_ahead() -> None:
    f = follower()
    assert f.due() == range(0)  # no clock yet
    assert f.take(0) is None
    assert published(f) == [0, 1, 2, 3, 4, 5]
    assert f.take(TS) is None
    assert published(f) == [6]
    assert f.take(TS) is None  # the same clock again: nothing new
    assert published(f) == []


def test_catch_up_jump_publishes_the_samples_in_between() -> None:
    f = follower()
    f.take(0)
    list(f.due())
    assert f.take(20 * TS) is None
    assert published(f) == list(range(6, 26))


def test_joining_computes_but_does_not_publish_older_samples() -> None:
    f = follower()
    assert f.take(300 * TS) is None  # the first clock may be far into the run
    due = list(f.due())
    assert due == list(range(0, 306))  # the generators run from sample 0
    assert [j for j in due if f.publishes(j)] == list(range(300, 306))


def test_end_of_run_bounds_the_lead() -> None:
    f = follower(n=10)
    f.take(8 * TS)
    assert list(f.due())[-1] == 10
    f.take(10 * TS)
    assert published(f) == []


def test_refused_clocks_change_nothing() -> None:
    f = follower()
    f.take(50 * TS)
    list(f.due())
    key, text = f.take(50 * TS + 7)
    assert key == "clock_grid" and "not on the 1000000 ns sample grid" in text
    key, text = f.take(49 * TS)
    assert key == "clock_back" and "time went back to t=0.049000 s (was 0.050000 s)" in text
    key, text = f.take(151 * TS)
    assert key == "clock_future" and "clock_jump_max (0.1 s) ahead of t=0.050000 s" in text
    key, text = f.take(1001 * TS)
    assert key == "clock_future" and "the run's end t=1 s" in text
    assert f.now_ns == 50 * TS and f.next == 56
    assert f.take(150 * TS) is None  # exactly the jump limit is taken


def test_first_clock_beyond_the_end_refused() -> None:
    f = follower(n=10)
    key, _ = f.take(11 * TS)
    assert key == "clock_future" and f.now_ns == -1 and f.first_k == -1
    assert f.take(9 * TS) is None and f.first_k == 9


def test_a_verified_clock_jumps_as_far_as_the_plant_is() -> None:
    """A time base with the plant's tag is the plant's: a reader that fell a history depth
    behind takes it, and every sample in between is computed and published; never past the
    run's end, never back."""
    f = follower()
    f.take(50 * TS)
    list(f.due())
    assert f.take(151 * TS) is not None  # unverified: beyond clock_jump_max
    assert f.take(900 * TS, verified=True) is None
    todo = f.due()
    assert todo == range(56, 906) and all(f.publishes(j) for j in todo)
    assert f.take(1001 * TS, verified=True)[0] == "clock_future"  # (the run's end)
    assert f.take(899 * TS, verified=True)[0] == "clock_back"


def test_an_unverified_jump_confirmed_by_the_next_clock_is_taken() -> None:
    """Without a key a plant that stalled (or a reader that fell behind) jumps past
    clock_jump_max once: the next clock near the new time confirms it; a stray clock far
    ahead, followed by clocks near the old time, never moves the node."""
    f = follower()
    f.take(50 * TS)
    list(f.due())
    assert f.take(400 * TS)[0] == "clock_future"  # a stray one
    assert f.take(51 * TS) is None and f.now_ns == 51 * TS  # the genuine ones go on
    assert f.take(401 * TS)[0] == "clock_future"  # (a genuine clock came since 400)
    assert f.take(52 * TS) is None
    assert f.take(500 * TS)[0] == "clock_future"  # a real jump: refused once
    assert f.take(501 * TS) is None and f.now_ns == 501 * TS  # confirmed
    assert f.due() == range(56, 507)
