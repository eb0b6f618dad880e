"""The plant's real-time bookkeeping with explicit times and counts: the plant-controller round
trips (``RoundTrips``) and whether real time holds (``RealTimeHealth``)."""

from __future__ import annotations

import pytest

from epw_plant.schedule import (
    HEALTH_EVERY,
    HEALTH_THRESHOLD,
    HEALTH_WINDOW,
    RealTimeHealth,
    RoundTrips,
)

MS = 1e-3


# --- RoundTrips -------------------------------------------------------------------------
def test_a_round_trip_is_from_the_state_sent_to_the_sample_answered():
    rt = RoundTrips()
    rt.sent(1, 10.0)
    rt.answered(1, 10.0 + 0.25 * MS)
    rt.sent(2, 11.0)
    rt.answered(2, 11.0 + 0.5 * MS)
    assert rt.values == pytest.approx([0.25 * MS, 0.5 * MS])


def test_sample_0_is_the_start_up_not_a_round_trip():
    rt = RoundTrips()
    rt.sent(0, 0.0)
    rt.answered(0, 3.0)  # the graph's start-up: seconds
    assert rt.values == [] and rt.p99() == 0.0 and rt.summary() == {"count": 0}


def test_only_the_answer_to_the_last_state_sent_counts_and_only_once():
    rt = RoundTrips()
    rt.sent(5, 1.0)
    rt.answered(4, 1.001)  # an older sample's commands (late): not this state's round trip
    assert rt.values == []
    rt.answered(5, 1.002)
    rt.answered(5, 1.003)  # a second answer of the same sample: counted once
    assert rt.values == pytest.approx([0.002])
    rt.answered(6, 1.004)  # answered before its state was sent: nothing to measure
    assert len(rt.values) == 1
    rt.sent(6, 2.0)
    rt.sent(7, 2.5)  # sample 6 never answered: the next state replaces it
    rt.answered(6, 2.6)
    rt.answered(7, 2.6)
    assert rt.values == pytest.approx([0.002, 0.1])


def _with(values: list[float]) -> RoundTrips:
    rt = RoundTrips()
    for k, v in enumerate(values, start=1):
        rt.sent(k, float(k))
        rt.answered(k, float(k) + v)
    return rt


def test_p99_is_of_the_last_1000_round_trips():
    # 100 values 1..100 ms (in a shuffled order): the 99th percentile is the largest but one
    values = [(i * 37 % 100 + 1) * MS for i in range(100)]
    assert sorted(values) == pytest.approx([i * MS for i in range(1, 101)])
    assert _with(values).p99() == pytest.approx(100 * MS)  # index int(0.99 * 100) = 99
    rt = _with(values[:10])
    assert rt.p99() == pytest.approx(max(values[:10]))
    # 500 slow ones, then 1000 fast ones: the slow ones are out of the window
    rt = _with([50 * MS] * 500 + [0.2 * MS] * 990 + [0.3 * MS] * 10)
    assert rt.p99() == pytest.approx(0.3 * MS)
    rt = _with([0.2 * MS] * 989 + [0.3 * MS] * 11)
    assert rt.p99() == pytest.approx(0.3 * MS)
    rt = _with([0.2 * MS] * 991 + [0.3 * MS] * 9)
    assert rt.p99() == pytest.approx(0.2 * MS)


def test_summary_has_the_exact_percentiles_of_every_round_trip():
    values = [i * MS for i in range(1, 2001)]  # 1 .. 2000 ms, every one kept
    s = _with(values[::-1]).summary()
    assert s["count"] == 2000
    assert s["p50"] == pytest.approx(values[1000])  # int(0.5 * 2000)
    assert s["p99"] == pytest.approx(values[1980])
    assert s["p999"] == pytest.approx(values[1998])
    assert s["max"] == pytest.approx(2000 * MS)
    assert set(s) == {"count", "p50", "p99", "p999", "max"}
    one = _with([0.7 * MS]).summary()
    assert one == pytest.approx({"count": 1, "p50": 0.7 * MS, "p99": 0.7 * MS,
                                 "p999": 0.7 * MS, "max": 0.7 * MS})


# --- RealTimeHealth ----------------------------------------------------------------------
def _feed(h: RealTimeHealth, lost_at: set[int], ks: range, lost: int = 0
          ) -> tuple[list[tuple[int, str]], int]:
    """Update ``h`` every sample of ``ks``, one sample lost at each of ``lost_at``; returns
    the warnings (sample, text) and the lost count at the end."""
    warnings = []
    for k in ks:
        lost += k in lost_at
        w = h.update(k, lost)
        if w is not None:
            warnings.append((k, w))
    return warnings, lost


def test_defaults():
    h = RealTimeHealth(1.0)
    assert (h.window, h.threshold, h.every) == (HEALTH_WINDOW, HEALTH_THRESHOLD, HEALTH_EVERY)
    assert (HEALTH_WINDOW, HEALTH_THRESHOLD, HEALTH_EVERY) == (1000, 0.01, 100)
    assert (h.share, h.behind, h.warned) == (0.0, False, False)


@pytest.mark.parametrize("kw", [{"threshold": 0.0}, {"threshold": 1.0}, {"threshold": -0.1},
                                {"every": 0}, {"window": 50, "every": 100}])
def test_bad_settings_are_refused(kw):
    with pytest.raises(ValueError, match="threshold=.*every=.*window="):
        RealTimeHealth(1.0, **kw)


def test_a_clean_run_never_warns():
    h = RealTimeHealth(1.0)
    warnings, _ = _feed(h, set(), range(5001))
    assert warnings == [] and h.share == 0.0 and not h.behind and not h.warned


def test_it_looks_only_every_n_samples():
    h = RealTimeHealth(1.0, window=1000, threshold=0.01, every=100)
    assert h.update(0, 0) is None
    # 50 samples lost between two looks: nothing seen until the next look
    for k in range(1, 100):
        assert h.update(k, k if k <= 50 else 50) is None
    assert (h.share, h.behind) == (0.0, False)
    w = h.update(100, 50)
    assert w is not None and h.share == pytest.approx(0.5) and h.behind


def test_the_threshold_is_strict_and_the_warning_comes_once():
    h = RealTimeHealth(1.0)
    warnings, lost = _feed(h, {10}, range(101))  # 1 of 100: exactly 1 %, holding
    assert warnings == [] and h.share == pytest.approx(0.01) and not h.behind
    warnings, lost = _feed(h, {110, 120}, range(101, 201), lost)  # 3 of 200: 1.5 %
    assert [k for k, _ in warnings] == [200] and h.behind and h.warned
    assert h.share == pytest.approx(0.015)
    text = warnings[0][1]
    assert text.startswith("real time is not holding: 3 of the last 200 samples (1.5 %) had "
                           "a late or missing command (threshold 1 %)")
    assert "rtf 1: run slower (--rtf 0.5)" in text
    # behind again, much worse: no second warning; the flag follows each look
    warnings, lost = _feed(h, set(range(201, 300)), range(201, 301), lost)
    assert warnings == [] and h.behind and h.share == pytest.approx(102 / 300)


def test_old_losses_leave_the_window():
    h = RealTimeHealth(2.0, window=1000, every=100)
    warnings, lost = _feed(h, set(range(1, 21)), range(1001))  # 20 lost in the first 100
    assert [k for k, _ in warnings] == [100] and "(--rtf 1)" in warnings[0][1]
    assert h.share == pytest.approx(20 / 1000) and h.behind
    _, lost = _feed(h, set(), range(1001, 1101), lost)
    assert h.share == pytest.approx(0.0) and not h.behind  # the window is [100, 1100] now
    # a later burst is seen over the last window only, and warns no more
    warnings, lost = _feed(h, set(range(1101, 1131)), range(1101, 1201), lost)
    assert warnings == [] and h.behind and h.share == pytest.approx(30 / 1000)


def test_the_advice_follows_the_current_rtf():
    h = RealTimeHealth(0.15)
    h.rtf = 0.3  # (the plant's rtf parameter changed during the run)
    warnings, _ = _feed(h, {50, 60}, range(101))
    assert len(warnings) == 1 and "rtf 0.3: run slower (--rtf 0.15)" in warnings[0][1]
    h = RealTimeHealth(0.1)
    warnings, _ = _feed(h, {50, 60}, range(101))
    assert "(--rtf 0.1)" in warnings[0][1]  # never advised below 0.1
