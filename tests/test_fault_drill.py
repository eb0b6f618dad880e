"""The fault drill's decisions (epw_sil.drill): catalogue, figures, verdicts, table.
No SIL run: the verdicts are fed synthetic figures."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from epw_sil import drill
from epw_sil.launcher import ROOT

MS = 1_000_000


def test_catalogue_names_and_selection():
    names = [f.name for f in drill.CATALOGUE]
    assert len(names) == len(set(names))
    for must in ("rt_controller_kill", "rogue_1e9V", "negative_stamp", "huge_stamp",
                 "publisher_only", "lockstep_controller_kill", "lockstep_trajectory_kill",
                 "lockstep_recorder_kill", "controller_restart", "sigterm_launcher",
                 "startup_failure", "cli", "hostile_flood", "hostile_flood_recorder"):
        assert must in names
    assert [f.name for f in drill.select(None, quick=False)] == names
    quick = drill.select(None, quick=True)
    assert quick and all(f.quick for f in quick) and len(quick) < len(names)
    assert [f.name for f in drill.select(["cli", "rogue_1e9V"], quick=False)] == [
        "rogue_1e9V", "cli"]  # catalogue order
    with pytest.raises(ValueError, match="unknown fault 'rouge_1e9V'; did you mean rogue_1e9V"):
        drill.select(["rouge_1e9V"], quick=False)


def test_sample_topics_are_the_contracts():
    from epw_msgs_py import codec
    from epw_msgs_py import contract as c

    plant = (*codec.PLANT_PAYLOAD_TOPICS, *codec.VOLTAGE_PAYLOAD_TOPICS)
    assert drill.PLANT_SAMPLE_TOPICS == plant
    assert drill.CONTROLLER_SAMPLE_TOPICS == codec.COMMAND_PAYLOAD_TOPICS
    assert drill.TRAJECTORY_SAMPLE_TOPICS == codec.REFERENCE_PAYLOAD_TOPICS
    assert set(drill.SAMPLE_TOPICS) == set(c.TOPICS) - {c.STEERING_ANGLE, c.CMD_VEL}
    assert set(drill.TAKEN_BY) == set(drill.FLOOD_FAMILIES)


def test_missing_samples_counts_grid_stamps_once():
    assert drill.missing_samples([0, MS, 2 * MS], 2, MS) == 0
    assert drill.missing_samples([0, 0, 2 * MS, 5 * MS, MS + 1, -MS], 2, MS) == 1
    lost = drill.lost_by_topic({"/a": [0, MS]}, ["/a", "/b"], 1, MS)
    assert lost == {"/a": 0, "/b": 2}


def test_stop_figures_rollback_distance_and_rest():
    r = drill.R_WHEEL
    # forward to 1.0 m at t = 1 s (held at 1.2 s), rolls back 2 cm, then still
    wheels = {}
    for k in range(0, 3001, 10):
        t = k * MS
        s = min(k, 1000) / 1000 - (0.02 if k > 1500 else 0.0)
        v = 0.0 if k > 1500 else 1.0
        wheels[t] = ((s / r, s / r), (v, v))
    f = drill.stop_figures(wheels, kill_t=0.5, held_t=1.2)
    assert f["rollback_m"] == pytest.approx(0.02)
    assert f["stopping_distance_m"] == pytest.approx(0.5)
    assert f["speed_after_hold"] == 2.0  # still moving at 1.4 s
    assert drill.stop_figures(wheels, 0.5, 1.4)["speed_after_hold"] == 0.0
    assert drill.stop_figures({}, 0.5, None)["rollback_m"] is None


def test_log_time_of_an_rclpy_line():
    text = ("[INFO] [1700000000.250000000] [epw_plant]: step 0\n"
            "[ERROR] [1700000002.500000000] [epw_plant]: SAFE STOP at t=0.3 s\n")
    assert drill.first_log_time(text, "SAFE STOP") == pytest.approx(1700000002.5)
    assert drill.first_log_time(text, "nothing") is None
    assert drill.log_time("no brackets") is None


def _rt_figures(**over):
    fig = {"n": 11500, "command_timeout": 0.05, "kill_t": 7.0, "exit": {"plant": 4},
           "drive": {"state": "held", "fault": "command timeout: no valid command for 0.050 s",
                     "fault_t": 7.04, "held_t": 8.3},
           "rollback_m": 0.01, "speed_after_hold": 1e-4, "stopping_distance_m": 1.5,
           "wheel_states": 11501, "logs_traceback": []}
    fig.update(over)
    return fig


def test_rt_kill_verdicts():
    row = drill.judge("rt_controller_kill", _rt_figures())
    assert row.verdict == "PASS", row.checks
    assert row.detect == "0.040 s" and row.exit == "plant 4"
    assert "distance 150.0 cm" in row.outcome
    late = drill.judge("rt_controller_kill", _rt_figures(
        drive={"state": "held", "fault": "command timeout", "fault_t": 7.2, "held_t": 8.3}))
    assert late.verdict == "FAIL"
    assert any(not ok and "safe stop 0.200 s after the kill" in t for ok, t in late.checks)
    assert drill.judge("rt_controller_kill", _rt_figures(rollback_m=0.06)).verdict == "FAIL"
    assert drill.judge("rt_controller_kill", _rt_figures(wheel_states=11000)).verdict == "FAIL"
    assert drill.judge("rt_controller_kill", _rt_figures(
        logs_traceback=["plant"])).verdict == "FAIL"


def _rogue_figures(**over):
    fig = {"exit": {"plant": 0}, "sent": 10, "bit_for_bit": True, "mismatch": None,
           "drive": {"state": "running", "counters": {"refused": 10, "invalid": 0}},
           "diagnostics_refused": 10, "forged_in_bag": 10, "forged_logged_before_stamp": 0,
           "lost": {"/clock": 0}}
    fig.update(over)
    return fig


def test_bit_for_bit_and_counting_verdicts():
    row = drill.judge("rogue_1e9V", _rogue_figures())
    assert row.verdict == "PASS", row.checks
    assert row.outcome == "10/10 refused, 10 in the bag; drive running"
    fig = _rogue_figures()
    fig["drive"]["counters"]["refused"] = 9
    assert drill.judge("rogue_1e9V", fig).verdict == "FAIL"
    # counted in the timing file but not in /diagnostics, or not in the bag (the plant's
    # input log), or logged before the sample it was stamped for
    for over in ({"diagnostics_refused": None}, {"diagnostics_refused": 9},
                 {"forged_in_bag": 0}, {"forged_in_bag": 9},
                 {"forged_logged_before_stamp": 1}, {"sent": 0, "forged_in_bag": 0}):
        row = drill.judge("rogue_1e9V", _rogue_figures(**over))
        assert row.verdict == "FAIL", over
    row = drill.judge("rogue_1e9V", _rogue_figures(bit_for_bit=False, mismatch="t=0.1 s"))
    assert row.verdict == "FAIL" and "first mismatch: t=0.1 s" in drill.format_failures([row])


def test_lockstep_kill_verdicts():
    merge = {"parts": ["epw_plant", "epw_controller", "epw_trajectory"],
             "incomplete": [["epw_controller", "no footer"]], "total": 30000}
    fig = {"killed": "controller", "peer_timeout": 2.0, "detect_s": 2.06,
           "drive": {"state": "held", "fault": "peer lost: controller epw_controller ..."},
           "named_in_log": True, "lost": {"/clock": 0}, "exit": {"plant": 4}, "merge": merge}
    assert drill.judge("lockstep_controller_kill", fig).verdict == "PASS"
    # the bag not merged, a part missing, the killed part not the cut one, or another one cut
    for m in (None, {**merge, "parts": ["epw_plant", "epw_trajectory"]},
              {**merge, "incomplete": []},
              {**merge, "incomplete": [["epw_plant", "x"], ["epw_controller", "y"]]}):
        assert drill.judge("lockstep_controller_kill", {**fig, "merge": m}).verdict == "FAIL"
    traj = {**fig, "killed": "trajectory", "named_in_log": True,
            "drive": {"state": "held", "fault": "peer lost: reference node lost ..."}}
    assert drill.judge("lockstep_trajectory_kill", traj).verdict == "FAIL"  # (controller's cut)
    traj["merge"] = {**merge, "incomplete": [["epw_trajectory", "no footer"]]}
    assert drill.judge("lockstep_trajectory_kill", traj).verdict == "PASS"
    assert drill.judge("lockstep_controller_kill", {**fig, "detect_s": 2.5}).verdict == "FAIL"
    assert drill.judge("lockstep_controller_kill", {**fig, "lost": {"/clock": 3}}
                       ).verdict == "FAIL"
    rec = {"killed": "recorder", "recorder_timeout": 2.0, "detect_s": 2.3,
           "stalled_logged": True, "done_all": True, "exit": {"plant": 0},
           "drive": {"state": "running", "recorder_lost": True, "unwatched": 5},
           "lost": {"/clock": 700}}
    row = drill.judge("lockstep_recorder_kill", rec)
    assert row.verdict == "PASS", row.checks
    assert row.lost.startswith("700 (clock 700")
    assert drill.judge("lockstep_recorder_kill", {**rec, "stalled_logged": False}
                       ).verdict == "FAIL"


def _flood_figures(recorder="parts", **over):
    fams = list(drill.FLOOD_FAMILIES)
    fig = {"families": fams, "per_family_goal": 10_000, "recorder": recorder,
           "sent_by_family": dict.fromkeys(fams, 10_500), "rate_per_s": 4000.0,
           "exit": {"plant": 0, "controller": 0, "trajectory": 0}, "bit_for_bit": True,
           "mismatch": None, "drive": {"state": "running", "counters": {
               "refused": 9000, "malformed": 1400, "stale": 100}},
           "hostile_in_bag": {"commands": 10400, "operator": 9000, "controller_inputs": 0,
                              "clock": 0},
           "diagnostics_final": {"epw_controller": {"refused_stale": "30",
                                                    "refused_bad0": "7"},
                                 "epw_trajectory": {"refused_clock": "12"}},
           "recorder_anomalies": 0, "recorder_anomalies_by_family": {}}
    if recorder == "node":
        fig["exit"]["recorder"] = 0
        fig["recorder_anomalies"] = 400
        fig["recorder_anomalies_by_family"] = dict.fromkeys(fams, 100)
        fig["hostile_in_bag"] = dict.fromkeys(fams, 10_000)
    fig.update(over)
    return fig


def test_flood_verdicts():
    row = drill.judge("hostile_flood", _flood_figures())
    assert row.verdict == "PASS", row.checks
    assert "controller 37, trajectory 12" in row.outcome and "commands 10400" in row.outcome
    bad = [
        {"hostile_in_bag": {"commands": 10399, "operator": 9000, "controller_inputs": 0,
                            "clock": 0}},  # a command received, counted, not in the bag
        {"hostile_in_bag": {"commands": 10400, "operator": 0, "controller_inputs": 0,
                            "clock": 0}},  # the reference node logged no operator input
        {"hostile_in_bag": {"commands": 10400, "operator": 9000, "controller_inputs": 3,
                            "clock": 0}},  # a forged drive state in a parts bag
        {"diagnostics_final": {"epw_trajectory": {"refused_clock": "12"}}},
        {"exit": {"plant": 0, "controller": 1, "trajectory": 0}},
        {"sent_by_family": {"commands": 10_500, "operator": 10_500,
                            "controller_inputs": 900, "clock": 10_500}},
    ]
    for over in bad:
        assert drill.judge("hostile_flood", _flood_figures(**over)).verdict == "FAIL", over
    node = _flood_figures("node")
    row = drill.judge("hostile_flood_recorder", node)
    assert row.verdict == "PASS", row.checks
    assert "recorder anomalies 400" in row.outcome and row.exit == "plant 0, recorder 0"
    by_fam = {**node["recorder_anomalies_by_family"], "operator": 0}
    assert drill.judge("hostile_flood_recorder", {**node, "recorder_anomalies_by_family": by_fam}
                       ).verdict == "FAIL"
    # forged inputs: no commands sent; every forged state and reference refused as forged
    # by the controller, the states by the reference node (its time base), the operator
    # inputs by the reference node (and in its input log), the forged and replayed progress
    # by the plant; /clock: no taker
    diag = {"epw_controller": {"refused_forged0": "260", "refused_forged1": "260"},
            "epw_trajectory": {"refused_time_forged": "260", "refused_steer_forged": "250",
                               "refused_vel_forged": "250"},
            "epw_plant": {"refused_progress_forged": "500", "refused_progress_replayed": "250"}}
    forged = _flood_figures(families=["operator", "controller_inputs", "clock"], forged=True,
                            per_family_goal=500,
                            sent_by_family={"operator": 500, "controller_inputs": 520,
                                            "clock": 520},
                            hostile_in_bag={"operator": 500, "controller_inputs": 0,
                                            "clock": 0},
                            progress_sent={"forged": 500, "replayed": 250},
                            diagnostics_final=diag)
    assert drill.judge("hostile_forged_inputs", forged).verdict == "PASS", \
        drill.judge("hostile_forged_inputs", forged).checks
    for key in ("refused_forged1", "refused_time_forged", "refused_steer_forged",
                "refused_vel_forged", "refused_progress_forged", "refused_progress_replayed"):
        less = {n: {k: v for k, v in vals.items() if k != key} for n, vals in diag.items()}
        assert drill.judge("hostile_forged_inputs", {**forged, "diagnostics_final": less}
                           ).verdict == "FAIL", key
    forged["diagnostics_final"] = {}
    assert drill.judge("hostile_forged_inputs", forged).verdict == "FAIL"


def test_sigterm_verdict_wants_the_parts_merged():
    fig = {"launcher_exit": 143, "left_after_15s": [], "bag_finished": True,
           "parts_left": [], "bag_messages": 1000, "exit_after_s": 1.2}
    assert drill.judge("sigterm_launcher", fig).verdict == "PASS"
    assert drill.judge("sigterm_launcher", {**fig, "parts_left": ["/tmp/x/parts/epw_plant"]}
                       ).verdict == "FAIL"
    assert drill.judge("sigterm_launcher", {**fig, "parts_left": None}).verdict == "FAIL"


def test_drill_error_is_a_fail_and_the_table_escapes_pipes():
    row = drill.judge("cli", {"error": "RuntimeError: no plant"})
    assert row.verdict == "FAIL" and "drill error" in row.outcome
    ok = drill.Row("x", "—", "a | b", "0", "0", "PASS")
    table = drill.format_table([ok, row])
    lines = table.splitlines()
    assert lines[0] == ("| fault | time to detect | outcome | messages lost | exit code | "
                        "verdict |")
    assert "a \\| b" in lines[2] and lines[3].endswith("| FAIL |")
    assert json.dumps(drill.jsonable({"a": math.nan, "b": (1, math.inf)}), allow_nan=False)


def test_script_lists_its_faults():
    p = subprocess.run([sys.executable, str(ROOT / "scripts" / "fault_drill.py"), "--list",
                        "--quick"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    assert [ln.split(" ")[0].rstrip(":") for ln in p.stdout.splitlines()] == [
        f.name for f in drill.select(None, quick=True)]
    bad = subprocess.run([sys.executable, str(ROOT / "scripts" / "fault_drill.py"), "--only",
                          "nope"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "unknown fault 'nope'" in bad.stderr
