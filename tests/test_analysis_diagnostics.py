"""Analysis of /diagnostics (per node: worst level, transitions, final values; the drive-state
figure) and of bags logged at receive time (samples joined by header stamp)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from testdata import ENCODERS, sample_values

from epw_analysis.diagnostics import DiagnosticsLog
from epw_analysis.load import analyze_bag
from epw_analysis.report import write_report
from epw_bag.writer import Rosbag2Writer
from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_sil.cli import analyze

ROOT = Path(__file__).resolve().parent.parent

MS = 1_000_000
STEPS = 400
DIAG = c.AUXILIARY_TOPICS[c.DIAGNOSTICS]


def _status(name: str, level: int, message: str, **values: object) -> DiagnosticStatus:
    return DiagnosticStatus(level=bytes([level]), name=name, message=message,
                            hardware_id="epw-sil",
                            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])


def _plant(k: int) -> DiagnosticStatus:
    """running / OK, then from sample 200 a safe stop (WARN), from 300 held (ERROR)."""
    if k < 200:
        return _status("epw_plant", 0, "running", drive_state="running", brake="released",
                       late_commands=0, fault="")
    if k < 300:
        return _status("epw_plant", 1, "safe stop: commands late", drive_state="safe_stop",
                       brake="released", late_commands=k - 199, fault="late commands")
    return _status("epw_plant", 2, "held: brake engaged", drive_state="held",
                   brake="engaged", late_commands=101, fault="late commands")


def write_bag(path: Path, *, receive_time: bool = False, diagnostics: bool = True,
              drive: bool = True, garbage: bool = False) -> Path:
    """STEPS samples of every contract topic; /diagnostics every 50 samples from the plant
    and the controller (both in one array, as an aggregator would, at 0 and 350 each alone).
    ``receive_time``: log times as a recorder logs them (the reference LEAD samples before
    its stamp, the plant's topics one sample after, a stretch of the reference 120 samples
    late), written in log-time order.  ``garbage``: one undecodable /diagnostics."""
    entries: list[tuple[int, int, str, bytes]] = []
    n = 0
    for k in range(STEPS):
        t = k * MS
        for topic, values in sample_values(k).items():
            if topic == c.CMD_VEL:
                continue
            lt = t
            if receive_time:
                if topic in (c.WHEEL_REFERENCE, c.STEERING_STATE):
                    lt = t + 120 * MS if 100 <= k < 150 else max(0, t - 25 * MS)
                elif topic != c.CLOCK:
                    lt = t + MS
            entries.append((lt, n, topic, codec.serialize(ENCODERS[topic](*values))))
            n += 1
        if diagnostics and k % 50 == 0:
            msg = DiagnosticArray()
            msg.header.stamp.sec, msg.header.stamp.nanosec = 0, t
            ctrl = _status("epw_controller", 0, "ok", clamped_commands=k // 50)
            msg.status = [ctrl] if k == 350 else [_plant(k)] if k == 0 else [_plant(k), ctrl]
            if not drive:
                msg.status = [ctrl]
            entries.append((t, n, c.DIAGNOSTICS, codec.serialize(msg)))
            n += 1
    if garbage:
        entries.append((STEPS * MS, n, c.DIAGNOSTICS, b"\x00\x01\x00\x00\x05"))
    entries.sort()
    with Rosbag2Writer(path) as w:
        w.add_contract_topics(t for t in c.TOPICS if t != c.CMD_VEL)
        if diagnostics:
            w.add_topic(c.DIAGNOSTICS, DIAG.type_name, DIAG.qos)
        for lt, _n, topic, data in entries:
            w.write(topic, data, lt)
    return path


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("diag")
    return {"ideal": write_bag(d / "ideal"), "recv": write_bag(d / "recv", receive_time=True),
            "plain": write_bag(d / "plain", diagnostics=False)}


def test_receive_time_logging_gives_the_same_analysis(bags):
    ideal, recv = analyze_bag(bags["ideal"]), analyze_bag(bags["recv"])
    assert ideal.samples == recv.samples == STEPS
    assert not recv.incomplete_samples and not recv.out_of_order_samples and not recv.gaps
    assert recv.wheels == ideal.wheels and recv.energy == ideal.energy
    assert recv.ts_s == pytest.approx(1e-3) and recv.t_end_s == pytest.approx(0.399)
    assert recv.final_grade == ideal.final_grade and recv.final_delta == ideal.final_delta


def test_node_diagnostics_worst_level_transitions_and_final_values(bags):
    run = analyze_bag(bags["ideal"])
    d = run.diagnostics
    assert d["messages"] == 8
    plant, ctrl = d["nodes"]["epw_plant"], d["nodes"]["epw_controller"]
    assert plant["messages"] == 7 and ctrl["messages"] == 7
    assert (plant["worst_level_name"], plant["level_name"]) == ("ERROR", "ERROR")
    assert [(t["log_time_s"], t["level_name"], t["message"]) for t in plant["transitions"]] == [
        (0.0, "OK", "running"), (pytest.approx(0.2), "WARN", "safe stop: commands late"),
        (pytest.approx(0.3), "ERROR", "held: brake engaged")]
    assert plant["transitions"][1]["stamp_s"] == pytest.approx(0.2)
    assert plant["values"] == {"drive_state": "held", "brake": "engaged",
                               "late_commands": "101", "fault": "late commands"}
    assert plant["series"] == {
        "drive_state": [[0.0, "running"], [pytest.approx(0.2), "safe_stop"],
                        [pytest.approx(0.3), "held"]],
        "brake": [[0.0, "released"], [pytest.approx(0.3), "engaged"]]}
    assert ctrl["worst_level_name"] == "OK" and len(ctrl["transitions"]) == 1
    assert ctrl["values"] == {"clamped_commands": "7"}
    assert analyze_bag(bags["recv"]).diagnostics["nodes"]["epw_plant"]["values"] == \
        plant["values"]


def test_report_shows_diagnostics_and_draws_the_drive_state(bags, tmp_path):
    assert analyze.main([str(bags["ideal"]), "--out", str(tmp_path / "rep"),
                         "--no-progress"]) == 0
    md = (tmp_path / "rep" / "metrics.md").read_text()
    assert "## Node diagnostics (/diagnostics)" in md
    assert "| `epw_plant` | 7 | ERROR | ERROR | held: brake engaged |" in md
    assert "| 0.2 | 0.200000 | WARN | safe stop: commands late |" in md
    assert "| drive_state | held |" in md and "| brake | engaged |" in md
    assert "[drive_state.png](drive_state.png)" in md
    png = tmp_path / "rep" / "drive_state.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    js = json.loads((tmp_path / "rep" / "metrics.json").read_text())
    assert js["diagnostics"]["nodes"]["epw_plant"]["worst_level"] == 2
    assert js["recorder"] is None  # written by the offline writer, not the recorder


def test_terminal_summary_and_comparison(bags, tmp_path, capsys):
    assert analyze.main([str(bags["ideal"]), str(bags["plain"]), "--out",
                         str(tmp_path / "cmp"), "--no-figures", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "diagnostics epw_plant: worst ERROR, final ERROR (held: brake engaged)" in out
    cmp = (tmp_path / "cmp" / "comparison.md").read_text()
    assert "| epw_plant worst diagnostic level | 0 OK, 1 WARN, 2 ERROR | 2 | n/a |" in cmp


def test_a_bag_without_diagnostics_analyses_as_before(bags, tmp_path):
    run = analyze_bag(bags["plain"])
    assert run.diagnostics is None and run.samples == STEPS and not run.warnings
    files = {f.name for f in write_report(run, tmp_path / "rep")}
    assert "drive_state.png" not in files and "fig06_displacement.png" in files
    md = (tmp_path / "rep" / "metrics.md").read_text()
    assert "diagnostics" not in md.lower() and "Recorder" not in md


def test_no_drive_state_no_figure_and_undecodable_diagnostics(tmp_path):
    run = analyze_bag(write_bag(tmp_path / "b", drive=False, garbage=True))
    assert set(run.diagnostics["nodes"]) == {"epw_controller"}
    assert run.decode_errors == {c.DIAGNOSTICS: 1}
    assert any(w.startswith("/diagnostics: 1 message(s) could not be decoded")
               for w in run.warnings)
    files = {f.name for f in write_report(run, tmp_path / "rep")}
    assert "drive_state.png" not in files


def test_a_bag_with_only_diagnostics(tmp_path):
    bag = tmp_path / "only"
    msg = DiagnosticArray(status=[_plant(0)])
    with Rosbag2Writer(bag) as w:
        w.add_topic(c.DIAGNOSTICS, DIAG.type_name, DIAG.qos)
        w.write_msg(c.DIAGNOSTICS, msg, 0)
        msg.status = [_plant(250)]
        w.write_msg(c.DIAGNOSTICS, msg, 250 * MS)
    run = analyze_bag(bag)
    assert not run.has_project_topics
    assert run.diagnostics["nodes"]["epw_plant"]["worst_level_name"] == "WARN"
    files = {f.name for f in write_report(run, tmp_path / "rep")}
    assert "drive_state.png" in files


def test_transitions_are_capped():
    log = DiagnosticsLog(max_transitions=3)
    for k in range(10):
        msg = DiagnosticArray(status=[_status("n", k % 2, f"m{k}")])
        log.feed(k * MS, msg)
    node = log.result()["nodes"]["n"]
    assert len(node["transitions"]) == 3 and node["transitions_dropped"] == 7
    assert node["worst_level_name"] == "WARN" and node["message"] == "m9"
