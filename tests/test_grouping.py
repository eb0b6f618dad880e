"""The controller's grouping of its inputs by stamp, with explicit stamp sequences: complete
samples, joining, stale/future/off-grid, duplicates and conflicts, skips, behind the plant."""

from __future__ import annotations

from epw_controller.grouping import StampGrouping

TS = 1_000_000  # ns
TOPICS = ("ws", "cr", "cl", "ref")


def msg(i: int, k: int, value: float = 0.0, ns: int = 0) -> tuple[int, float, int]:
    return (k * TS + ns, value, i)


def feed(g: StampGrouping, k: int, order: tuple[int, ...] = (0, 1, 2, 3)) -> list[object]:
    results = [g.add(i, msg(i, k)) for i in order]
    assert all(r is None for r, _ in results)
    return [s for _, s in results]


def test_complete_when_all_four_are_there_in_any_order() -> None:
    g = StampGrouping(TS, 10, TOPICS)
    slots = feed(g, 0, (3, 1, 0, 2))
    assert slots[:3] == [None, None, None]
    assert slots[3] == [msg(0, 0), msg(1, 0), msg(2, 0), msg(3, 0)]
    assert g.take(0) == (range(0), False)
    assert g.k == 1 and g.pending == {}


def test_interleaved_samples() -> None:
    g = StampGrouping(TS, 10, TOPICS)
    # the reference runs ahead; states of two samples interleave
    for k in range(5):
        assert g.add(3, msg(3, k)) == (None, None)
    assert g.add(0, msg(0, 0))[1] is None
    assert g.add(1, msg(1, 0))[1] is None
    assert g.add(0, msg(0, 1))[1] is None
    assert g.add(2, msg(2, 0))[1] is not None
    assert g.take(0) == (range(0), True)  # wheel state of sample 1 is there: behind
    assert sorted(g.pending) == [TS, 2 * TS, 3 * TS, 4 * TS]


def test_stale_refused_once_joined() -> None:
    g = StampGrouping(TS, 10, TOPICS)
    assert g.add(0, msg(0, 5)) == (None, None)  # joining: any stamp
    feed(g, 3)
    g.take(3 * TS)
    assert g.k == 4
    assert 5 * TS not in g.pending or g.pending[5 * TS][0] is not None  # newer one kept
    refusal, slot = g.add(1, msg(1, 3))
    assert slot is None and refusal[0] == "stale1"
    assert "stale stamp t=0.003000 s, awaiting t=0.004000 s" in refusal[1]


def test_future_and_grid() -> None:
    g = StampGrouping(TS, 10, TOPICS)
    assert g.add(0, msg(0, 5000)) == (None, None)  # joining: any stamp, however far
    feed(g, 0)
    g.take(0)
    assert g.add(0, msg(0, 11)) == (None, None)  # exactly the window ahead of sample 1
    refusal, _ = g.add(0, msg(0, 12))
    assert refusal[0] == "future0"
    refusal, _ = g.add(2, msg(2, 4, ns=1))
    assert refusal[0] == "grid2" and "not on the 1000000 ns sample grid" in refusal[1]


def test_duplicate_and_conflict() -> None:
    g = StampGrouping(TS, 10, TOPICS)
    assert g.add(1, msg(1, 2, 1.0)) == (None, None)
    refusal, _ = g.add(1, msg(1, 2, 1.0))
    assert refusal[0] == "dup1"
    refusal, _ = g.add(1, msg(1, 2, 9.0))
    assert refusal[0] == "conflict1" and "keeping the first" in refusal[1]
    assert g.pending[2 * TS][1] == msg(1, 2, 1.0)


def test_skipped_samples_and_older_pending_dropped() -> None:
    g = StampGrouping(TS, 100, TOPICS)
    feed(g, 0)
    g.take(0)
    g.add(0, msg(0, 1))  # sample 1 never completes
    g.add(0, msg(0, 2))
    feed(g, 4)
    skipped, behind = g.take(4 * TS)
    assert list(skipped) == [1, 2, 3] and not behind
    assert g.pending == {} and g.k == 5
    assert g.complete(4 * TS) is None


def test_complete_is_only_for_pending_full_samples() -> None:
    g = StampGrouping(TS, 10, TOPICS)
    feed(g, 2)
    g.add(0, msg(0, 3))
    assert g.complete(2 * TS) is not None
    assert g.complete(3 * TS) is None
    assert g.complete(7 * TS) is None
