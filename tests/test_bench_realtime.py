"""The real-time benchmark's judging (``benchmarks/bench_realtime.py``): made-up run records,
no ROS."""

from __future__ import annotations

import math

import pytest

from benchmarks.bench_realtime import (
    HEADERS,
    RunRecord,
    allowed_share,
    cpu_model,
    exit_code,
    format_table,
    lateness_stats,
    markdown_table,
    percentile,
    run_checks,
    run_json,
    table_rows,
    verdicts,
)


def rec(run: int = 1, sleep_late: float = 0.0, steps: int = 10_000, late: int = 0,
        missed: int = 0, drive: str = "running", err_mm: float | None = 0.05,
        error: str = "") -> RunRecord:
    return RunRecord(run=run, sleep={"late_share": sleep_late, "p99_ms": 0.2}, steps=steps,
                     late=late, missed=missed, overruns=0, drive=drive, max_error_mm=err_mm,
                     wall_s=10.0, error=error)


def test_the_allowance_is_one_percent_or_three_times_the_sleep_loop():
    assert allowed_share(0.0) == pytest.approx(0.01)
    assert allowed_share(0.002) == pytest.approx(0.01)
    assert allowed_share(0.01) == pytest.approx(0.03)
    assert allowed_share(math.nan) == pytest.approx(0.01)


def test_late_plus_missed_against_the_allowance():
    assert run_checks(rec(late=50, missed=50), True)["timing"]  # 1.0 %: on the limit
    assert not run_checks(rec(late=51, missed=50), True)["timing"]
    # a noisy machine: 2 % of the sleep loop's periods late allows 6 %
    assert run_checks(rec(sleep_late=0.02, late=300, missed=300), True)["timing"]
    assert not run_checks(rec(sleep_late=0.02, late=301, missed=300), True)["timing"]
    assert not run_checks(rec(steps=0), True)["timing"]  # no samples at all


def test_drive_state_and_failed_runs():
    assert run_checks(rec(), True)["passed"]
    for state in ("safe_stop", "held", "unknown"):
        c = run_checks(rec(drive=state), True)
        assert c["drive"] is False and c["passed"] is False
    assert not run_checks(rec(error="run failed: no end within 60 s"), True)["passed"]


def test_position_error_judged_only_for_the_built_in_controller():
    assert not run_checks(rec(err_mm=0.11), True)["passed"]
    assert not run_checks(rec(err_mm=None), True)["passed"]
    c = run_checks(rec(err_mm=5.0), False)
    assert c["error"] is None and c["passed"] is True


def test_verdicts_and_pass_count():
    runs = [rec(1), rec(2, drive="safe_stop"), rec(3, late=500), rec(4, err_mm=0.2)]
    goals = verdicts(runs, True)
    assert [g.passed for g in goals] == [False, False, False, False]
    assert "failed: runs 2" in goals[0].detail
    assert "failed: runs 3" in goals[1].detail
    assert "failed: runs 4" in goals[2].detail and "0.2000 mm" in goals[2].detail
    assert goals[3].detail == "1 / 4 runs"
    assert exit_code(goals) == 1
    good = verdicts([rec(1), rec(2)], True)
    assert all(g.passed for g in good) and good[-1].detail == "2 / 2 runs"
    assert exit_code(good) == 0


def test_outside_controller_error_is_not_judged():
    goals = verdicts([rec(1, err_mm=3.0)], False)
    assert goals[2].passed is None and "not judged" in goals[2].detail
    assert exit_code(goals) == 0
    assert exit_code(verdicts([], True)) == 1  # no run is no pass


def test_table_rows_and_formats():
    rows = table_rows([rec(1), rec(12, late=400, drive="safe_stop", err_mm=None)], True)
    assert all(len(r) == len(HEADERS) for r in rows)
    assert rows[0][-1] == "yes" and rows[1][-1] == "NO"
    assert rows[1][5] == "4.00" and rows[1][7] == "-" and rows[1][8] == "safe_stop"
    text = format_table(rows).splitlines()
    assert len(text) == 3 and len({len(line) for line in text}) == 1  # aligned columns
    md = markdown_table(rows).splitlines()
    assert md[0].startswith("| run |") and set(md[1]) <= set("|-:")
    assert md[1].count("|") == len(HEADERS) + 1 and md[3].startswith("| 12 |")
    # as many columns in every line: the header's max|e| escaped
    assert {line.replace("\\|", "").count("|") for line in md} == {len(HEADERS) + 1}


def test_lateness_figures():
    lat = [0.0001] * 97 + [0.0015, 0.002, 0.005]
    s = lateness_stats(lat, 0.001)
    assert s["periods"] == 100 and s["late_share"] == pytest.approx(0.03)
    assert s["median_ms"] == pytest.approx(0.1) and s["p99_ms"] == pytest.approx(2.0)
    assert s["max_ms"] == pytest.approx(5.0)
    assert percentile([3.0, 1.0, 2.0], 0.5) == 2.0 and math.isnan(percentile([], 0.5))


def test_cpu_model():
    assert cpu_model("processor\t: 0\nmodel name\t: AMD EPYC 7B13\n") == "AMD EPYC 7B13"
    assert cpu_model("processor : 0\n") == "unknown"


def test_json_record_keeps_the_drive_state_beside_the_checks():
    j = run_json(rec(drive="safe_stop", late=200), True)
    assert j["drive"] == "safe_stop" and j["error"] == ""
    assert j["late_missed_share"] == pytest.approx(0.02)
    assert j["allowed_share"] == pytest.approx(0.01)
    assert j["checks"] == {"drive": False, "timing": False, "error": True, "passed": False}
