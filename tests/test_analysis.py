"""Analysis of bags: metrics equal the offline simulation's, figures, comparison, bad bags."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from testdata import ROSBAG2_FIXTURES as FIXTURES

from epw_analysis.compare import write_comparison
from epw_analysis.load import analyze_bag
from epw_analysis.report import metrics_markdown, write_report
from epw_analysis.result import AnalysisError, RunAnalysis
from epw_analysis.series import Decimated, Envelope, Intervals
from epw_analysis.topics import SERIES_INDEX
from epw_bag.opener import open_bag
from epw_bag.writer import Rosbag2Writer
from epw_msgs_py import contract as c
from epw_sil.cli import analyze, simulate
from epw_sim.metrics import MetricsAccumulator

ROOT = Path(__file__).resolve().parent.parent


@dataclass
class SimBag:
    path: Path
    metrics: MetricsAccumulator
    report: dict


def _simulate(out: Path, argv: list[str]) -> SimBag:
    args = simulate.parse_args([*argv, "--out", str(out)])
    scn = simulate.build_scenario(args)
    sink = simulate.BagSink(out, "zstd")
    result, metrics, wall = simulate.simulate(scn, sink)
    sink.writer.close()
    return SimBag(out, metrics, simulate.report(scn, result, metrics, wall))


@pytest.fixture(scope="module")
def fsmc(tmp_path_factory) -> SimBag:
    """The paper scenario with FSMC, simulated into a bag (slope and steering inside)."""
    return _simulate(tmp_path_factory.mktemp("fsmc") / "fsmc", [])


@pytest.fixture(scope="module")
def smc_short(tmp_path_factory) -> SimBag:
    d = tmp_path_factory.mktemp("smc")
    scn = d / "short.yaml"
    scn.write_text("duration: 1.5\n")
    return _simulate(d / "smc", ["--controller", "smc", "--scenario", str(scn)])


@pytest.fixture(scope="module")
def fsmc_run(fsmc) -> RunAnalysis:
    return analyze_bag(fsmc.path)


def test_metrics_equal_the_offline_simulation(fsmc, fsmc_run):
    want = fsmc.metrics.summary()
    got = fsmc_run.wheels
    assert got is not None
    for side in ("right", "left"):
        for key, value in want[side].items():
            assert got[side][key] == pytest.approx(value, rel=1e-12, abs=1e-15), (side, key)
    assert fsmc_run.samples == fsmc.metrics.n == 11501
    assert fsmc_run.ts_s == pytest.approx(1e-3)
    assert not fsmc_run.warnings and not fsmc_run.problems and not fsmc_run.missing


def test_energy_matches_the_plant_audit(fsmc, fsmc_run):
    e, audit = fsmc_run.energy, fsmc.report["energy"]
    assert e is not None
    # sampled estimates of the integrals the plant integrates inside each period
    assert e["input_J"] == pytest.approx(audit["input_J"], rel=1e-4)
    assert e["input_right_J"] + e["input_left_J"] == pytest.approx(e["input_J"], rel=1e-12)
    assert e["copper_J"] == pytest.approx(audit["copper_J"], rel=1e-3)
    assert e["friction_J"] == pytest.approx(audit["friction_J"], rel=1e-4)
    assert e["gravity_work_J"] == pytest.approx(audit["gravity_work_J"], rel=1e-4)
    assert e["magnetic_change_J"] == pytest.approx(audit["magnetic_change_J"], rel=1e-9)
    assert abs(e["electrical_residual_J"]) < 1e-4 * e["input_J"]
    assert abs(e["kinetic_change_J"] - audit["kinetic_change_J"]) < 1e-4 * e["input_J"]


def test_intervals_path_and_envelopes(fsmc_run):
    run = fsmc_run
    (a, b), = run.slope_change_intervals
    assert a == pytest.approx(4.5, abs=2e-3) and b == pytest.approx(5.5, abs=2e-3)
    assert run.slope_intervals[0][0] == pytest.approx(4.5, abs=2e-3)
    assert run.slope_intervals[-1][1] == pytest.approx(11.5)
    assert run.final_grade == pytest.approx(0.10)
    assert run.final_delta == pytest.approx(math.radians(-0.1))
    assert run.steering_change_intervals[0][0] == pytest.approx(6.0, abs=5e-3)
    xy = run.path_xy
    assert xy is not None and 100 < len(xy) <= 4097
    assert xy[-1, 1] == pytest.approx(17.8, abs=0.01) and xy[-1, 2] < 0  # a right turn
    env = run.envelope
    assert env is not None and env.used <= env.capacity
    lo, hi = env.extent(SERIES_INDEX["vm_r"])
    assert hi == pytest.approx(run.wheels["right"]["peak_v_mag_V"], rel=1e-12)
    lo, hi = env.extent(SERIES_INDEX["e_l"])
    assert max(-lo, hi) == pytest.approx(run.wheels["left"]["max_pos_error_m"] * 1e3, rel=1e-9)


def test_report_files(fsmc_run, tmp_path):
    files = write_report(fsmc_run, tmp_path / "rep")
    names = {f.name for f in files}
    want = {f"{stem}.png" for stem, *_ in __import__(
        "epw_analysis.plots", fromlist=["FIGURES"]).FIGURES}
    assert want | {"fig05_reference.png", "path.png", "metrics.md", "metrics.json"} <= names
    for f in files:
        assert f.stat().st_size > (20_000 if f.suffix == ".png" else 500), f
    md = (tmp_path / "rep" / "metrics.md").read_text()
    assert "| max &#124;S - S_ref&#124; |" in md and "electrical input" in md
    assert "No timing statistics topic" in md
    js = json.loads((tmp_path / "rep" / "metrics.json").read_text())
    assert js["wheels"]["left"]["peak_abs_i_q_A"] == fsmc_run.wheels["left"]["peak_abs_i_q_A"]
    assert js["energy_method"].startswith("sum over sample intervals")


def test_comparison_of_two_bags(fsmc, smc_short, fsmc_run, tmp_path):
    smc = analyze_bag(smc_short.path)
    for side in ("right", "left"):
        assert smc.wheels[side]["tv_v_q_per_s_Vps"] == pytest.approx(
            smc_short.metrics.summary()[side]["tv_v_q_per_s_Vps"], rel=1e-12)
    files = write_comparison([fsmc_run, smc], tmp_path / "cmp", figures=False)
    assert [f.name for f in files] == ["comparison.md", "comparison.json"]
    md = (tmp_path / "cmp" / "comparison.md").read_text()
    assert "| fsmc | smc | smc / fsmc |" in md
    js = json.loads((tmp_path / "cmp" / "comparison.json").read_text())
    assert [r["label"] for r in js["runs"]] == ["fsmc", "smc"]
    row = next(r for r in js["table"] if r["metric"].startswith("TV(Vq) per s (right)"))
    assert row["values"]["smc"] > 50 * row["values"]["fsmc"]  # SMC chatters


def test_cli_overlay_of_two_bags(fsmc, smc_short, tmp_path, capsys):
    out = tmp_path / "cmp"
    rc = analyze.main([str(fsmc.path), str(smc_short.path), "--out", str(out),
                       "--labels", "FSMC,SMC", "--no-progress"])
    assert rc == 0
    for name in ("comparison.md", "comparison.json", "fig14_vq.png", "fig08_displacement_error"
                 ".png", "path.png", "FSMC/metrics.json", "SMC/metrics.md"):
        assert (out / name).stat().st_size > 500, name
    text = capsys.readouterr().out
    assert "report: " in text and "comparison.md" in text


def test_cli_usage_errors(fsmc, tmp_path, capsys):
    assert analyze.main([str(fsmc.path), str(fsmc.path)]) == 2
    assert "give --out" in capsys.readouterr().err
    assert analyze.main([str(fsmc.path), "--labels", "a,b", "--out", str(tmp_path)]) == 2
    assert analyze.main([str(tmp_path / "nope"), "--out", str(tmp_path)]) == 2
    assert "no such bag" in capsys.readouterr().err


@pytest.mark.rosbag2_fixtures
@pytest.mark.parametrize("name", ["talker", "wbag"])
def test_fixtures_from_rosbag2_say_there_are_no_project_topics(name, tmp_path, capsys):
    bag = FIXTURES / name
    run = analyze_bag(bag)
    assert not run.has_project_topics and run.samples == 0
    assert "std_msgs/msg/String" in {t for t, _n in run.bag_topics.values()}
    assert c.WHEEL_STATES in run.missing
    rc = analyze.main([str(bag), "--out", str(tmp_path / "rep"), "--no-progress"])
    assert rc == analyze.EXIT_NO_PROJECT_TOPICS == 3
    cap = capsys.readouterr()
    assert "none of the project's topics" in cap.out and "none of the project's" in cap.err
    md = (tmp_path / "rep" / "metrics.md").read_text()
    assert "None of the project's topics are in this bag" in md and "std_msgs/msg/String" in md
    assert json.loads((tmp_path / "rep" / "metrics.json").read_text())[
        "has_project_topics"] is False


def test_empty_bag_names_the_empty_topics(tmp_path, capsys):
    with Rosbag2Writer(tmp_path / "empty") as w:
        w.add_contract_topics()
    run = analyze_bag(tmp_path / "empty")
    assert not run.has_project_topics
    assert "declared in this bag but none can be read" in run.no_topics_reason
    assert run.missing[c.WHEEL_STATES].startswith("has no messages")
    assert analyze.main([str(tmp_path / "empty"), "--quiet"]) == 3
    assert "declared in this bag" in capsys.readouterr().err
    assert (tmp_path / "empty" / "report" / "metrics.md").exists()


def test_truncated_bag_still_reports(fsmc, tmp_path):
    (mcap,) = sorted(fsmc.path.glob("*.mcap"))
    data = mcap.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    run = analyze_bag(cut)
    assert run.problems and "truncated" in " ".join(run.problems)
    assert 1000 < run.samples < 11501
    assert run.wheels["right"]["max_pos_error_m"] > 0
    assert run.energy is not None and run.energy["input_J"] > 0
    rc = analyze.main([str(cut), "--no-figures", "--no-progress", "--quiet"])
    assert rc == 0
    md = (tmp_path / "cut_report" / "metrics.md").read_text()
    assert "problem reading the bag" in md and "truncated" in md


def _copy(src: Path, dst: Path, *, drop: Iterable[str] = (), end_ns: int = 300_000_000,
          retype: dict[str, str] | None = None, corrupt: str | None = None,
          every: dict[str, int] | None = None, grade_float: bool = False,
          start_ns: int = 0, steering_float: bool = False) -> Path:
    """A copy of ``src`` between ``start_ns`` and ``end_ns`` without ``drop``, with topics of
    ``retype`` declared as another type, every 10th message of ``corrupt`` cut short, only
    every n-th message of the topics of ``every``, ``/epw/grade`` as the former
    std_msgs/Float64 if ``grade_float``, ``/epw/steering_angle`` as std_msgs/Float64 if
    ``steering_float``."""
    from epw_msgs_py.codec import decode_steering, read_vector3_stamped, serialize
    from epw_msgs_py.convert import float64

    retype, every, drop = retype or {}, every or {}, set(drop)
    if grade_float:
        retype = {**retype, c.GRADE: "std_msgs/msg/Float64"}
    if steering_float:
        retype = {**retype, c.STEERING_ANGLE: "std_msgs/msg/Float64"}
    with open_bag(src) as b, Rosbag2Writer(dst) as w:
        for name, info in b.topics.items():
            if name not in drop:
                w.add_topic(name, retype.get(name, info.type))
        k: dict[str, int] = {}
        for topic, lt, data in b.messages([t for t in b.topics if t not in drop],
                                          start_ns=start_ns, end_ns=end_ns):
            k[topic] = k.get(topic, 0) + 1
            if topic == c.GRADE and grade_float:
                data = serialize(float64(read_vector3_stamped(data)[1]))
            elif topic == c.STEERING_ANGLE and steering_float:
                data = serialize(float64(decode_steering(data)[1]))
            elif topic in retype:
                data = b"\x00\x01\x00\x00\x02\x00\x00\x00a\x00\x00\x00"  # a String "a"
            elif topic == corrupt and k[topic] % 10 == 0:
                data = data[:10]
            if topic in every and (k[topic] - 1) % every[topic]:
                continue
            w.write(topic, data, lt)
    return dst


def test_missing_topics_are_named_and_the_rest_is_reported(fsmc, tmp_path):
    bag = _copy(fsmc.path, tmp_path / "partial", drop={c.MOTOR_STATES, c.GRADE, c.ODOM})
    run = analyze_bag(bag)
    assert set(run.missing) == {c.MOTOR_STATES, c.GRADE, c.ODOM}
    assert "not in the bag" in run.missing[c.MOTOR_STATES]
    assert run.samples == 301  # 0 to 300 ms inclusive
    w = run.wheels["right"]
    assert w["peak_abs_cem_Nm"] is None and w["max_pos_error_m"] > 0
    assert run.energy["mechanical_J"] is None and run.energy["input_J"] > 0
    assert run.energy["gravity_work_J"] is None
    files = {f.name for f in write_report(run, tmp_path / "rep")}
    assert "fig10_cem.png" not in files and "path.png" not in files
    assert "fig14_vq.png" in files
    md = (tmp_path / "rep" / "metrics.md").read_text()
    assert f"missing `{c.MOTOR_STATES}`" in md and "| n/a | n/a |" in md


def test_wrong_types_and_undecodable_messages(fsmc, tmp_path):
    bag = _copy(fsmc.path, tmp_path / "odd", retype={c.WHEEL_STATES: "std_msgs/msg/String"},
                corrupt=c.RIGHT_MOTOR_VOLTAGE)
    run = analyze_bag(bag)
    assert "has type std_msgs/msg/String, expected sensor_msgs/msg/JointState" in \
        run.missing[c.WHEEL_STATES]
    assert run.decode_errors == {c.RIGHT_MOTOR_VOLTAGE: 30}
    assert any("could not be decoded" in w for w in run.warnings)
    assert run.incomplete_samples == 30 and run.samples == 271
    assert run.wheels["right"]["max_pos_error_m"] is None
    assert run.wheels["left"]["peak_v_mag_V"] > 0


@pytest.mark.parametrize("steering_float", [False, True])
def test_former_contract_and_sparse_optional_topics(fsmc, tmp_path, steering_float):
    """/epw/grade as Float64 (before it was stamped), no /epw/steering_state (shading from
    /epw/steering_angle, JointState or Float64), odometry at a tenth of the rate: every sample
    still counts."""
    bag = _copy(fsmc.path, tmp_path / "old", drop={c.STEERING_STATE}, grade_float=True,
                every={c.ODOM: 10}, start_ns=4_000_000_000, end_ns=8_000_000_000,
                steering_float=steering_float)
    run = analyze_bag(bag)
    assert run.samples == 4001 and not run.incomplete_samples and not run.missing
    (a, b), = run.slope_change_intervals
    assert a == pytest.approx(4.5, abs=2e-3) and b == pytest.approx(5.5, abs=2e-3)
    assert run.final_grade == pytest.approx(0.1)
    (a, b), = run.steering_change_intervals
    assert a == pytest.approx(6.0, abs=2e-3) and b == pytest.approx(7.5, abs=2e-3)
    assert run.final_delta == pytest.approx(math.radians(-0.1))
    assert run.path_xy is not None and len(run.path_xy) > 100
    assert run.energy["gravity_work_J"] > 0


def test_only_optional_topics_give_no_samples(fsmc, tmp_path):
    keep = {c.ODOM, c.GRADE, c.CLOCK}
    bag = _copy(fsmc.path, tmp_path / "odom", drop=set(c.TOPICS) - keep, end_ns=50_000_000)
    run = analyze_bag(bag)
    assert run.has_project_topics and run.samples == 0 and run.wheels is None
    assert any("none of the drive topics" in w for w in run.warnings)
    assert write_report(run, tmp_path / "rep")[0].name == "metrics.md"


def test_terminal_table_reads_na_without_the_topic(fsmc, tmp_path):
    """analyze.py prints metrics.format_table: a metric whose topic is missing reads n/a."""
    bag = _copy(fsmc.path, tmp_path / "partial", drop={c.MOTOR_STATES})
    lines = analyze.metrics_text(analyze_bag(bag)).splitlines()
    cem = next(line for line in lines if line.startswith("peak |Cem|"))
    assert cem.split()[-3:] == ["n/a", "n/a", "N*m"]
    iq = next(line for line in lines if line.startswith("peak |Iq|"))
    assert float(iq.split()[-3]) > 0.5  # 0.8 A in the first 0.3 s that _copy keeps
    assert lines[-1].startswith("energy in")


def test_wheel_radius_scales_positions(fsmc, fsmc_run):
    bag = fsmc.path
    run = analyze_bag(bag, wheel_radius=0.34)
    assert run.wheels["left"]["final_pos_m"] == pytest.approx(
        2 * fsmc_run.wheels["left"]["final_pos_m"], rel=1e-12)
    with pytest.raises(AnalysisError, match="wheel radius"):
        analyze_bag(bag, wheel_radius=-1.0)
    with pytest.raises(AnalysisError, match="wheel radius=True"):  # a bool is not a number
        analyze_bag(bag, wheel_radius=True)


def test_realtime_counters_from_a_stats_topic(fsmc, fsmc_run, tmp_path):
    """A bag with a timing-statistics topic (as a real-time plant would publish) reports
    its late/missed counters.  A JointState whose names label the counters stands in for
    the plant node's message here."""
    from sensor_msgs.msg import JointState

    from epw_msgs_py.codec import serialize

    dst = tmp_path / "rt"
    with open_bag(fsmc.path) as b, Rosbag2Writer(dst) as w:
        for name, info in b.topics.items():
            w.add_topic(name, info.type)
        w.add_topic("/epw/plant/stats", "sensor_msgs/msg/JointState")
        for topic, lt, data in b.messages(end_ns=200_000_000):
            w.write(topic, data, lt)
            if topic == c.CLOCK and lt % 50_000_000 == 0:
                late = float(lt // 50_000_000)
                st = JointState(name=["late_commands", "missed_commands", "steps"],
                                position=[late, 1.0, lt / 1e6])
                w.write("/epw/plant/stats", serialize(st), lt)
    run = analyze_bag(dst)
    info = run.realtime["topics"]["/epw/plant/stats"]
    assert info["messages"] == 5
    assert info["counters"] == {"position.late_commands": 4.0,
                                "position.missed_commands": 1.0}
    assert run.samples == 201
    md = metrics_markdown(run)
    assert "position.late_commands | 4 |" in md
    assert fsmc_run.realtime is None  # no stats topic: an offline run


def test_progress_bar_on_request(fsmc, tmp_path):
    import io

    buf = io.StringIO()
    analyze_bag(fsmc.path, progress=buf)
    text = buf.getvalue()
    assert "100.0%" in text and "msgs" in text and text.endswith("\n")


def test_envelope_keeps_extremes_in_bounded_memory():
    env = Envelope(2, capacity=64)
    t = np.arange(100_000) * 1e-3
    y = np.column_stack((np.sin(t), np.where(np.arange(len(t)) == 77_777, 5.0, 0.0)))
    for k in range(0, len(t), 1000):
        env.feed(t[k:k + 1000], y[k:k + 1000])
    assert env.used <= 64
    assert env.extent(1) == (0.0, 5.0)
    tt, yy = env.points(1)
    assert yy.max() == 5.0 and tt[np.argmax(yy)] == pytest.approx(77.777, abs=env.width)
    lo, hi = env.extent(0)
    assert lo == pytest.approx(-1, abs=1e-6) and hi == pytest.approx(1, abs=1e-6)


def test_decimated_and_intervals():
    d = Decimated(1, capacity=100)
    for k in range(0, 10_000, 333):
        d.feed(np.arange(k, min(k + 333, 10_000), dtype=float)[:, None])
    arr = d.array()
    assert len(arr) <= 101 and arr[0, 0] == 0 and arr[-1, 0] == 9999
    assert np.all(np.diff(arr[:-1, 0]) == d.stride)
    iv = Intervals(gap=0.0015)
    t = np.arange(20) * 1e-3
    iv.feed(t[:10], np.array([0, 1, 1, 0, 1, 0, 0, 0, 1, 1], bool))
    iv.feed(t[10:], np.array([1, 0, 0, 0, 0, 0, 0, 0, 0, 1], bool))
    assert iv.result() == [(0.001, 0.002), (0.004, 0.004), (0.008, 0.010), (0.019, 0.019)]


@pytest.mark.rosbag2_fixtures
def test_script_runs_as_a_program(tmp_path):
    bag = FIXTURES / "talker"
    p = subprocess.run([sys.executable, str(ROOT / "scripts" / "analyze.py"), str(bag),
                        "--out", str(tmp_path / "r")], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 3, p.stderr
    assert "none of the project's topics" in p.stdout
    assert "Traceback" not in p.stderr
