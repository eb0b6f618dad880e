"""The recorder logs receive times and never dies of a message: the timing rules, the
callbacks in-process, and a recorder process fed bad stamps over DDS."""

from __future__ import annotations

import json
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from rclpy.parameter import Parameter
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from epw_bag.opener import open_bag
from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_msgs_py.auth import KEY_ENV, CommandAuth
from epw_nodekit.nodebase import OK, WARN
from epw_recorder.node import (
    ABSURD,
    CLOCK_BACK,
    CLOCK_JUMP,
    MALFORMED,
    METADATA_NAME,
    NEGATIVE,
    ReceiveClock,
    RecorderNode,
    StampAudit,
    SystemClock,
    all_topics,
    read_stamp,
    recorder_metadata,
)
from epw_sil.launcher import ROOT, next_domain, ros_context, sil_env

MS = 1_000_000
S = 1_000_000_000
BAD_CMD_STAMP = -983_222_785  # the stamp that once crashed the recorder
HUGE_STAMP = (2**31 - 1) * S  # made a bag 68 years long


# --- pure rules ----------------------------------------------------------------------------
def test_read_stamp_takes_plain_cdr_only():
    assert read_stamp(codec.clock(1_500_000_123)) == 1_500_000_123
    assert read_stamp(codec.vector3_stamped(BAD_CMD_STAMP, 1.0, 2.0)) == BAD_CMD_STAMP
    assert read_stamp(b"\x00\x00\x00\x00" + struct.pack(">iI", 3, 7)) == 3 * S + 7  # big endian
    assert read_stamp(b"\x00\x01\x00\x00" + b"\x00" * 7) is None  # too short
    assert read_stamp(b"\x00\x07\x00\x00" + b"\x00" * 8) is None  # not plain CDR
    assert read_stamp(b"\x00\x01\x00\x00" + struct.pack("<iI", 1, S)) is None  # nsec >= 1e9


def test_receive_clock_moves_only_by_plausible_steps():
    clk = ReceiveClock(max_jump_ns=60 * S)
    assert clk.now() == 0 and not clk.valid
    assert clk.advance(None) == MALFORMED and not clk.valid
    assert clk.advance(-1) == NEGATIVE and clk.now() == 0
    assert clk.advance(100 * S) is None and clk.valid  # the first clock may be anywhere
    assert clk.advance(100 * S) is None  # a repeated clock is fine
    assert clk.advance(99 * S) == CLOCK_BACK and clk.now() == 100 * S
    assert clk.advance(161 * S) == CLOCK_JUMP and clk.now() == 100 * S
    assert clk.advance(160 * S) is None and clk.now() == 160 * S  # exactly the limit
    assert clk.advance(HUGE_STAMP) == CLOCK_JUMP and clk.now() == 160 * S
    with pytest.raises(ValueError, match="max_jump_ns=0"):
        ReceiveClock(0)


def test_system_clock_never_goes_back():
    times = iter([5, 7, 6, 9])
    clk = SystemClock(lambda: next(times))
    assert [clk.now() for _ in range(4)] == [5, 7, 7, 9]


def test_stamp_audit_kinds_counts_and_metadata():
    audit = StampAudit(tolerance_ns=10 * S)
    at = 20 * S
    assert audit.problem(codec.vector3_stamped(25 * S, 0, 0), at) is None
    assert audit.problem(codec.vector3_stamped(31 * S, 0, 0), at) == ABSURD
    assert audit.problem(codec.vector3_stamped(31 * S, 0, 0), at, compare=False) is None
    assert audit.problem(codec.vector3_stamped(9 * S, 0, 0), at) == ABSURD
    assert audit.problem(codec.vector3_stamped(BAD_CMD_STAMP, 0, 0), at) == NEGATIVE
    assert audit.problem(b"\x00\x01\x00\x00", at) == MALFORMED
    audit.count("/a", NEGATIVE)
    audit.count("/a", NEGATIVE)
    audit.count("/b", MALFORMED)
    audit.error("/a", KeyError("x"))
    assert audit.total_anomalies == 3 and audit.total_errors == 1
    assert audit.summary() == ("/a negative_stamp 2, /b malformed 1, "
                               "/a callback_errors 1 (KeyError: 'x')")
    meta = recorder_metadata(audit, {"/a": 4, "/b": 1}, "system clock", 60.0, 10.0)
    assert all(isinstance(v, str) for v in meta.values())
    assert json.loads(meta["anomalies_by_topic"]) == {"/a": {NEGATIVE: 2}, "/b": {MALFORMED: 1}}
    assert meta["messages"] == "5" and meta["anomalies"] == "3"
    assert meta["callback_errors"] == "1"


def test_diagnostics_is_recorded_by_default():
    topics = all_topics()
    assert topics[c.DIAGNOSTICS].type_name == "diagnostic_msgs/msg/DiagnosticArray"
    assert set(c.TOPICS) < set(topics)


# --- the node's callbacks, in-process (no DDS timing involved) ------------------------------
def test_callbacks_record_everything_and_never_raise(tmp_path):
    from rclpy.executors import SingleThreadedExecutor

    ctx = ros_context(next_domain())
    bag = tmp_path / "bag"
    node = RecorderNode(context=ctx, parameter_overrides=[
        Parameter("out", value=str(bag)), Parameter("use_sim_time", value=True),
        Parameter("stamp_tolerance", value=5.0), Parameter("max_clock_jump", value=60.0)])
    try:
        spec = all_topics()
        clock = node._callback(c.CLOCK, spec[c.CLOCK])
        cmd = node._callback(c.RIGHT_MOTOR_VOLTAGE, spec[c.RIGHT_MOTOR_VOLTAGE])
        steer = node._callback(c.STEERING_ANGLE, spec[c.STEERING_ANGLE])
        assert node.report()[0] == OK
        clock(codec.clock(1 * S))
        cmd(codec.vector3_stamped(BAD_CMD_STAMP, 1.0, 2.0))
        cmd(codec.vector3_stamped(HUGE_STAMP, 1.0, 2.0))
        cmd(b"\x00\x01\x00\x00")
        clock(codec.clock(1000 * S))  # jump: ignored
        clock(b"\x00\x01\x00")  # malformed (and of the wrong size for a Clock)
        clock(codec.clock(2 * S))
        cmd(codec.vector3_stamped(2 * S, 1.0, 2.0))
        steer(b"\x00\x01\x00\x00\x01")  # cut short
        steer(codec.steering(10**18, 0.1))  # (a front-end's clock: no stamp anomaly)
        level, text, values = node.report()
        assert level == WARN and "6 stamp anomalies" in text
        assert values["anomalies"] == 6 and values["callback_errors"] == 0
        assert node.audit.anomalies == {
            c.RIGHT_MOTOR_VOLTAGE: {NEGATIVE: 1, ABSURD: 1, MALFORMED: 1},
            c.CLOCK: {CLOCK_JUMP: 1, MALFORMED: 1}, c.STEERING_ANGLE: {MALFORMED: 1}}
        node.finish(SingleThreadedExecutor(context=ctx))
        cmd(codec.vector3_stamped(2 * S, 1.0, 2.0))  # the bag is closed: counted, not raised
        assert node.audit.errors == {c.RIGHT_MOTOR_VOLTAGE: 1}
        assert node.report()[0] == WARN
    finally:
        node.destroy_node()
        ctx.try_shutdown()
    with open_bag(bag) as b:
        got = [(t, lt) for t, lt, _ in b.messages()
               if t != c.DIAGNOSTICS]
    assert got == [(c.CLOCK, 1 * S), (c.RIGHT_MOTOR_VOLTAGE, 1 * S),
                   (c.RIGHT_MOTOR_VOLTAGE, 1 * S), (c.RIGHT_MOTOR_VOLTAGE, 1 * S),
                   (c.CLOCK, 1 * S), (c.CLOCK, 1 * S), (c.CLOCK, 2 * S),
                   (c.RIGHT_MOTOR_VOLTAGE, 2 * S), (c.STEERING_ANGLE, 2 * S),
                   (c.STEERING_ANGLE, 2 * S)]


# --- a recorder process over DDS -------------------------------------------------------------
def _wait(cond, what: str, spin, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        spin()


def test_recorder_process_survives_bad_stamps_and_leaves_a_readable_bag(tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.experimental.events_executor import EventsExecutor
    from rclpy.node import Node

    domain = next_domain()
    bag = tmp_path / "bag"
    log = tmp_path / "recorder.log"
    env = sil_env(tmp_path, domain)
    ctx = ros_context(domain)
    node = Node("bad_stamps", context=ctx)
    ex = EventsExecutor(context=ctx)
    ex.add_node(node)
    topics = (c.CLOCK, c.RIGHT_MOTOR_VOLTAGE, c.LEFT_MOTOR_VOLTAGE, c.STEERING_ANGLE)
    pubs = {t: node.create_publisher(c.TOPICS[t].msg_class, t, c.TOPICS[t].qos)
            for t in topics}
    progress: list[int] = []
    status: dict[str, dict] = {}

    def on_diag(msg: DiagnosticArray) -> None:
        for s in msg.status:
            status[s.name] = {"level": s.level[0], **{kv.key: kv.value for kv in s.values}}

    prog = c.topic(c.RECORDER_PROGRESS)
    auth = CommandAuth(env[KEY_ENV])  # (the run's key: its progress is tagged)
    node.create_subscription(prog.msg_class, prog.name,
                             lambda d: progress.append(codec.decode_progress(d, auth)),
                             prog.qos, raw=True)
    diag = c.AUXILIARY_TOPICS[c.DIAGNOSTICS]
    node.create_subscription(DiagnosticArray, diag.name, on_diag, diag.qos)

    def spin() -> None:
        ex.spin_once(timeout_sec=0.01)

    def send(topic: str, data: bytes) -> None:
        pubs[topic].publish(data)

    with open(log, "wb") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "epw_recorder.node", "--ros-args",
             "-p", f"out:={bag}",
             "-p", "use_sim_time:=true", "-p", "stamp_tolerance:=5.0"],
            stdout=out, stderr=subprocess.STDOUT, env=env, cwd=str(ROOT))
    try:
        _wait(lambda: all(p.get_subscription_count() >= 1 for p in pubs.values()),
              "the recorder's subscriptions", spin)
        for k in range(20):
            send(c.CLOCK, codec.clock(k * MS))
        _wait(lambda: progress, "the recorder's progress", spin)
        assert progress == [19 * MS]
        send(c.RIGHT_MOTOR_VOLTAGE, codec.vector3_stamped(BAD_CMD_STAMP, 1.0, 2.0))
        send(c.RIGHT_MOTOR_VOLTAGE, codec.vector3_stamped(HUGE_STAMP, 1.0, 2.0))
        send(c.LEFT_MOTOR_VOLTAGE, b"\x00\x01\x00\x00")
        send(c.LEFT_MOTOR_VOLTAGE, codec.vector3_stamped(19 * MS, 1.0, 2.0))
        send(c.STEERING_ANGLE, codec.steering(10**18, 0.1))
        for data in (codec.clock(1000 * S), b"\x00\x01\x00\x00\x01", codec.clock(-S),
                     codec.clock(10 * MS)):
            send(c.CLOCK, data)
        for k in range(20, 40):
            send(c.CLOCK, codec.clock(k * MS))
        me = "epw_recorder"
        _wait(lambda: status.get(me, {}).get("receive_time_ns") == str(39 * MS)
              and status[me].get("anomalies") == "7", "the recorder's report", spin)
        assert status[me]["level"] == WARN and proc.poll() is None
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0, log.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        node.destroy_node()
        ctx.try_shutdown()
    text = log.read_text()
    assert "Traceback" not in text and "anomalies: /epw/right_motor/voltage" in text
    # a finished bag: metadata.yaml, sane duration, every message kept
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["starting_time"]["nanoseconds_since_epoch"] == 0
    assert info["duration"]["nanoseconds"] == 39 * MS
    with open_bag(bag) as b:
        counts = {t: i.message_count for t, i in b.topics.items() if i.message_count}
        assert b.duration_ns == 39 * MS
    assert {k: v for k, v in counts.items() if k != c.DIAGNOSTICS} == {
        c.CLOCK: 44, c.RIGHT_MOTOR_VOLTAGE: 2, c.LEFT_MOTOR_VOLTAGE: 2,
        c.STEERING_ANGLE: 1}
    assert counts[c.DIAGNOSTICS] >= 1
    # an independent reader: mcap (file order = the recorder's order; the counters record)
    with open(bag / "bag_0.mcap", "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        times = [m.log_time for _s, _c, m in reader.iter_messages(log_time_order=False)]
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert times == sorted(times) and 0 <= times[0] and times[-1] == 39 * MS
    rec = meta[METADATA_NAME]
    assert json.loads(rec["anomalies_by_topic"]) == {
        c.RIGHT_MOTOR_VOLTAGE: {NEGATIVE: 1, ABSURD: 1},
        c.LEFT_MOTOR_VOLTAGE: {MALFORMED: 1},
        c.CLOCK: {CLOCK_JUMP: 1, MALFORMED: 1, NEGATIVE: 1, CLOCK_BACK: 1}}
    assert rec["callback_errors"] == "0" and rec["receive_time"] == "/clock (use_sim_time)"
    # and rosbags: the same messages; the recorder's /diagnostics decode
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        assert r.message_count == sum(counts.values())
        diags = [r.deserialize(raw, conn.msgtype) for conn, _t, raw in
                 r.messages([x for x in r.connections if x.topic == c.DIAGNOSTICS])]
    mine = [s for d in diags for s in d.status if s.name == "epw_recorder"]
    assert mine and mine[-1].level == WARN and mine[-1].hardware_id == "epw-sil"


def test_bag_writer_metadata_record(tmp_path):
    from epw_bag.errors import BagError
    from epw_bag.writer import Rosbag2Writer

    with Rosbag2Writer(tmp_path / "b") as w:
        w.add_topic(c.CLOCK, "rosgraph_msgs/msg/Clock")
        w.write(c.CLOCK, codec.clock(5), 5)
        with pytest.raises(BagError, match="wrong size|another type"):
            w.write(c.CLOCK, b"\x00\x01\x00\x00", 6)
        w.write(c.CLOCK, b"\x00\x01\x00\x00", 6, strict=False)
        with pytest.raises(BagError, match="times must be integers"):
            w.write(c.CLOCK, codec.clock(5), -1, strict=False)
        w.add_metadata("epw_test", {"a": "1"})
        with pytest.raises(BagError, match="'rosbag2'"):
            w.add_metadata("rosbag2", {})
        with pytest.raises(BagError, match="must be str"):
            w.add_metadata("x", {"a": 1})  # type: ignore[dict-item]
    with open(tmp_path / "b" / "b_0.mcap", "rb") as f:
        reader = make_reader(f)
        meta = [(m.name, m.metadata) for m in reader.iter_metadata()]
        assert [lt for _s, _c, m in reader.iter_messages() for lt in [m.log_time]] == [5, 6]
    assert ("epw_test", {"a": "1"}) in meta and meta[-1][0] == "rosbag2"
    assert Path(tmp_path / "b" / "metadata.yaml").exists()
