"""The plant's real-time stepping schedule with explicit times: deadlines, catch-up, overruns,
re-anchoring."""

from __future__ import annotations

import subprocess
import sys

import pytest

from epw_plant.schedule import MAX_CATCHUP, RealTimeSchedule

TS = 1e-3


class FakeRun:
    """A run of ``n`` samples whose steps advance a fake clock by ``cost`` s each."""

    def __init__(self, n: int, now: float = 0.0, cost: float = 0.0) -> None:
        self.k, self.n, self.now, self.cost = 0, n, now, cost
        self.stepped: list[int] = []

    def clock(self) -> float:
        return self.now

    def step(self) -> int | None:
        self.stepped.append(self.k)
        self.now += self.cost
        if self.k == self.n:
            return None
        self.k += 1
        return self.k


def test_module_imports_no_rclpy() -> None:
    code = ("import sys, epw_plant.schedule, epw_plant.backpressure, epw_plant.commands, "
            "epw_plant.liveness, epw_controller.grouping, epw_trajectory.clock; "
            "sys.exit('rclpy' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_deadlines() -> None:
    s = RealTimeSchedule()
    s.anchor(10.0, 0, TS, 2.0)  # twice real time: 0.5 ms per sample
    assert s.period == pytest.approx(5e-4)
    assert s.next_due(0) == pytest.approx(10.0005)
    assert s.next_due(9) == pytest.approx(10.005)
    s.anchor(20.0, 7, TS, 1.0)  # re-anchored at sample 7: it is due now
    assert s.next_due(7) == pytest.approx(20.001)


def test_on_time_one_step_per_tick() -> None:
    run, s = FakeRun(100), RealTimeSchedule()
    s.anchor(0.0, 0, TS, 1.0)
    for _ in range(5):
        run.now = s.next_due(run.k) + 1e-6
        s.tick(run.k, run.clock, run.step)
    assert run.stepped == [0, 1, 2, 3, 4]
    assert s.overruns == 0


def test_not_due_takes_nothing() -> None:
    run, s = FakeRun(100, now=0.0005), RealTimeSchedule()
    s.anchor(0.0, 0, TS, 1.0)
    s.tick(0, run.clock, run.step)
    assert run.stepped == []


def test_catch_up_counts_overruns() -> None:
    run, s = FakeRun(100), RealTimeSchedule()
    s.anchor(0.0, 0, TS, 1.0)
    run.now = 0.0045  # 4 samples due (a 3.5 ms stall)
    s.tick(0, run.clock, run.step)
    assert run.stepped == [0, 1, 2, 3]
    assert s.overruns == 3  # every step after the first of the tick
    t0 = s.t0
    assert t0 == 0.0  # not re-anchored


def test_long_stall_re_anchors() -> None:
    run, s = FakeRun(10_000), RealTimeSchedule()
    s.anchor(0.0, 0, TS, 1.0)
    run.now = 0.2  # 200 samples due
    s.tick(0, run.clock, run.step)
    assert len(run.stepped) == MAX_CATCHUP
    assert s.overruns == (MAX_CATCHUP - 1) + (200 - MAX_CATCHUP)
    # the current sample is due now: no race through the remaining 150 samples
    assert s.next_due(run.k) == pytest.approx(0.2 + TS)
    run.now = 0.2 + 0.5 * TS
    s.tick(run.k, run.clock, run.step)
    assert len(run.stepped) == MAX_CATCHUP


def test_re_anchor_uses_the_clock_after_the_steps() -> None:
    run, s = FakeRun(10_000, cost=1e-4), RealTimeSchedule(max_catchup=5)
    s.anchor(0.0, 0, TS, 1.0)
    run.now = 0.1
    s.tick(0, run.clock, run.step)
    assert run.stepped == [0, 1, 2, 3, 4]
    assert s.next_due(5) == pytest.approx(0.1 + 5e-4 + TS)


def test_end_of_run_stops_the_tick() -> None:
    run, s = FakeRun(3), RealTimeSchedule()
    s.anchor(0.0, 0, TS, 1.0)
    run.now = 0.02  # 20 due, the run has 4 samples (0..3)
    s.tick(0, run.clock, run.step)
    assert run.stepped == [0, 1, 2, 3]
    assert s.overruns == 3
