"""scripts/simulate.py: the bag it writes reads back with independent readers; bad input."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from epw_msgs_py import contract as c
from epw_sil.cli import simulate
from epw_sim.offline import run
from epw_sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def short_bag(tmp_path_factory):
    d = tmp_path_factory.mktemp("sim")
    scn_file = d / "short.yaml"
    scn_file.write_text("duration: 0.25\ngrade:\n  points: [[0.0, 0.0], [0.2, 0.05]]\n")
    out = d / "bag"
    assert simulate.main(["--scenario", str(scn_file), "--out", str(out), "--quiet"]) == 0
    recs = []
    run(load_scenario(scn_file), recs.append)
    return out, recs


def _expected(rec) -> dict[str, list[float]]:
    o, a, cmd = rec.out, rec.applied, rec.cmd
    return {
        c.WHEEL_STATES: [*o.wheel_angle, *o.wheel_speed, *o.wheel_torque],
        c.RIGHT_MOTOR_CURRENT: [o.i_d[0], o.i_q[0]],
        c.LEFT_MOTOR_CURRENT: [o.i_d[1], o.i_q[1]],
        c.RIGHT_MOTOR_VOLTAGE: [a.v_d[0], a.v_q[0], a.magnitude[0]],
        c.DRIVE_STATE: [*o.wheel_angle, *o.i_d, *o.wheel_speed, *o.i_q, *o.wheel_torque,
                        0.0, 0.0],  # offline: no tag (the Cem are on /epw/motor_states)
        c.DRIVE_COMMAND: [*cmd.v_d, *cmd.v_q, 0.0, 0.0],  # offline: no tags
        c.SLIDING_SURFACE: [cmd.sigma[0], cmd.sigma[1]],
        c.WHEEL_REFERENCE: [*rec.ref0[0], *rec.ref0[1], *rec.ref0[2], *rec.ref1[2]],
        c.GRADE: [o.grade],
        c.STEERING_ANGLE: [rec.delta_cmd],
        c.ODOM: [o.pose[0], o.pose[1], o.speed],
    }


def _values(topic: str, msg) -> list[float]:
    if topic == c.WHEEL_STATES:
        return [*msg.position, *msg.velocity, *msg.effort]
    if topic in (c.DRIVE_STATE, c.DRIVE_COMMAND):
        names = c.STATE_JOINTS if topic == c.DRIVE_STATE else c.MOTOR_JOINTS
        assert (msg.header.frame_id, list(msg.name)) == (c.PROTOCOL, list(names))
        return [*msg.position, *msg.velocity, *msg.effort]
    if topic in (c.RIGHT_MOTOR_CURRENT, c.LEFT_MOTOR_CURRENT, c.SLIDING_SURFACE, c.GRADE):
        n = {c.GRADE: 1}.get(topic, 2)
        return [msg.vector.x, msg.vector.y][:n]
    if topic == c.RIGHT_MOTOR_VOLTAGE:
        return [msg.vector.x, msg.vector.y, msg.vector.z]
    if topic == c.WHEEL_REFERENCE:
        return [*msg.points[0].positions, *msg.points[0].velocities,
                *msg.points[0].accelerations, *msg.points[1].accelerations]
    if topic == c.STEERING_ANGLE:
        assert list(msg.name) == [c.STEERING_JOINT] and list(msg.effort) == [0.0]  # untagged
        return [*msg.position]
    if topic == c.ODOM:
        return [msg.pose.pose.position.x, msg.pose.pose.position.y, msg.twist.twist.linear.x]
    raise AssertionError(topic)


def _check_all(decoded, recs) -> int:
    want = {k: [_expected(r)[k] for r in recs] for k in _expected(recs[0])}
    seen = dict.fromkeys(want, 0)
    for topic, log_ns, msg in decoded:
        if topic not in want:
            continue
        i = seen[topic]
        assert log_ns == recs[i].t_ns
        assert _values(topic, msg) == want[topic][i], (topic, i)
        seen[topic] += 1
    assert all(n == len(recs) for n in seen.values()), seen
    return sum(seen.values())


def test_bag_reads_back_with_rosbags_every_message(short_bag):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out, recs = short_bag
    ts = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([out], default_typestore=ts) as reader:
        assert reader.message_count == 15 * len(recs)

        def gen():
            for con, t, raw in reader.messages():
                yield con.topic, t, reader.deserialize(raw, con.msgtype)

        assert _check_all(gen(), recs) == 11 * len(recs)


def test_bag_reads_back_with_mcap_ros2_decoder(short_bag):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out, recs = short_bag
    (mcap_file,) = out.glob("*.mcap")
    with mcap_file.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"

        def gen():
            for _schema, channel, message, msg in reader.iter_decoded_messages():
                yield channel.topic, message.log_time, msg

        _check_all(gen(), recs)


def test_bag_metadata_is_rosbag2_v9(short_bag):
    import yaml

    out, recs = short_bag
    meta = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["ros_distro"] == "jazzy"
    assert meta["message_count"] == 15 * len(recs)
    assert meta["relative_file_paths"] == ["bag_0.mcap"]


def test_summary_report_is_written(short_bag):
    out, _ = short_bag
    text = (out / "report" / "summary.txt").read_text()
    assert "max |S - S_ref|" in text and "energy residual" in text


@pytest.mark.parametrize(
    "content, args, needle",
    [
        ("foo: 1\n", [], "unknown key 'foo'"),
        ("controller:\n  gain: 3\n", [], "unknown key 'gain'"),
        ("", ["--ts", "-0.001"], "ts=-0.001"),
        ("", ["--encoder-lines", "-1"], "sensors encoder_lines=-1: must be an integer in"),
        ("", ["--delay-compensation", "-2"], "controller delay_compensation=-2"),
        (None, [], "cannot read"),
    ],
)
def test_bad_input_one_message_nonzero_exit_no_bag(tmp_path, content, args, needle):
    scn = tmp_path / "s.yaml"
    if content is not None:
        scn.write_text(content)
    out = tmp_path / "bag"
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "simulate.py"), "--scenario", str(scn),
         "--out", str(out), *args],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 2
    assert needle in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def test_sensor_and_controller_flags_reach_the_scenario(tmp_path):
    args = simulate.parse_args(["--scenario", str(ROOT / "scenarios" / "encoder_delay.yaml"),
                                "--controller", "smc", "--accel-filter-tau", "0.003",
                                "--delay-compensation", "1", "--delay-samples", "2"])
    scn = simulate.build_scenario(args)
    assert (scn.sensors.encoder_lines, scn.sensors.delay_samples) == (2500, 2)
    assert (scn.controller.kind, scn.controller.accel_filter_tau,
            scn.controller.delay_compensation) == ("smc", 0.003, 1)
    assert scn.controller.k_right == 20.0  # the rest of the section stays the file's
    shipped = simulate.build_scenario(simulate.parse_args(
        ["--scenario", str(ROOT / "scenarios" / "encoder_delay_compensated.yaml")]))
    assert shipped.controller.delay_compensation == 1 and shipped.sensors.delay_samples == 1
    for path in sorted((ROOT / "scenarios").glob("*.yaml")):  # every shipped file loads
        assert load_scenario(path).sensors.encoder_lines == 2500, path
    mismatch = load_scenario(ROOT / "scenarios" / "encoder_delay_mismatch.yaml")
    assert mismatch.params.phi_f == 0.054 and mismatch.model.phi_f == 0.06


def test_existing_output_folder_is_refused(tmp_path, capsys):
    out = tmp_path / "bag"
    out.mkdir()
    assert simulate.main(["--out", str(out)]) == 2
    assert "already exists" in capsys.readouterr().err


def test_failed_run_leaves_no_partial_bag(tmp_path, monkeypatch):
    out = tmp_path / "bag"

    def boom(*a, **k):
        raise RuntimeError("simulated failure")

    monkeypatch.setattr(simulate, "simulate", boom)
    with pytest.raises(RuntimeError):
        simulate.main(["--out", str(out)])
    assert not out.exists()


def test_summary_numbers_are_finite(short_bag):
    import json

    out, _ = short_bag
    rep = json.loads((out / "report" / "summary.json").read_text())
    assert math.isfinite(rep["energy"]["relative_residual"])
    assert rep["wheels"]["right"]["peak_v_mag_V"] > 0
