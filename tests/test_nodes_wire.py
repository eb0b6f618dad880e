"""The nodes' wire codecs (epw_msgs_py.codec) against step_msgs / convert, without middleware."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import pytest
import step_msgs as sm
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_msgs_py import convert as cv
from epw_msgs_py.auth import CommandAuth
from epw_msgs_py.errors import ContractError
from epw_sim.offline import run
from epw_sim.scenario import load_scenario


@pytest.fixture(scope="module")
def records():
    scn = dataclasses.replace(load_scenario(), duration=0.2)
    recs = []
    run(scn, recs.append)
    return recs


def _same(payload: bytes, topic: str, msg) -> None:
    """``payload`` decodes to ``msg`` exactly, has rclpy's length and zero padding only where
    rclpy's bytes differ."""
    assert deserialize_message(payload, type(msg)) == msg, topic
    ref = codec.serialize(msg)
    assert len(payload) == len(ref), topic
    for a, b in zip(payload, ref):
        assert a == b or a == 0, topic  # differences only in (rclpy's random) padding


@pytest.mark.parametrize("k", [0, 57, 150])
def test_encoders_match_step_msgs(records, k):
    rec = records[k]
    t = rec.t_ns + 7  # a stamp with nanoseconds
    args = (rec.ref0, rec.ref1, t, 1_000_000, rec.delta_cmd, rec.delta, rec.delta_rate)
    groups = [
        (sm.plant_messages(rec.out, t), codec.plant_payloads(rec.out, t),
         codec.PLANT_PAYLOAD_TOPICS),
        (sm.voltage_messages(rec.applied, t), codec.voltage_payloads(rec.applied, t),
         codec.VOLTAGE_PAYLOAD_TOPICS),
        (sm.command_messages(rec.cmd, t), codec.command_payloads(rec.cmd, t),
         codec.COMMAND_PAYLOAD_TOPICS),
        (sm.reference_messages(*args), codec.reference_payloads(*args),
         codec.REFERENCE_PAYLOAD_TOPICS),
    ]
    pairs = []
    for msgs, payloads, topics in groups:
        assert tuple(topic for topic, _ in msgs) == topics
        assert len(payloads) == len(topics)
        pairs += zip(msgs, payloads)
    assert len(pairs) == 14  # 8 plant (drive state, clock, 6 views), 2 + 2 + 2
    assert codec.PLANT_PAYLOAD_TOPICS[:2] == (c.DRIVE_STATE, c.CLOCK)
    assert codec.COMMAND_PAYLOAD_TOPICS == (c.DRIVE_COMMAND, c.SLIDING_SURFACE)
    for (topic, msg), payload in pairs:
        _same(payload, topic, msg)


def test_small_encoders_match_convert():
    _same(codec.clock(3_000_000_001), c.CLOCK, cv.clock(3_000_000_001))
    _same(codec.steering(7, -0.25, None), c.STEERING_ANGLE, cv.steering(7, -0.25))
    _same(codec.twist_stamped(5, 1.5, -0.5), c.CMD_VEL, cv.twist_stamped(5, 1.5, -0.5))
    stats = JointState(name=list(c.PLANT_STATS_NAMES), position=[1.0, 2.0, 3.0, 4.0])
    stats.header.stamp.nanosec = 9
    _same(codec.plant_stats(9, 1, 2, 3, 4), c.PLANT_STATS, stats)
    assert codec.stamp_ns(codec.clock(3_000_000_001)) == 3_000_000_001
    cmd = cv.joint_state(11, c.MOTOR_JOINTS, (1.0, -2.0), (3.0, 4.5), (0.25, -0.5), c.PROTOCOL)
    _same(codec.drive_command(11, (1.0, -2.0), (3.0, 4.5), (0.25, -0.5)), c.DRIVE_COMMAND, cmd)
    state = cv.joint_state(12, c.STATE_JOINTS, (1.0, 2.0, 0.1, 0.2), (3.0, 4.0, 5.0, 6.0),
                           (7.0, 8.0, 0.0, 0.0), c.PROTOCOL)
    _same(codec.drive_state(12, (1.0, 2.0), (3.0, 4.0), (0.1, 0.2), (5.0, 6.0), (7.0, 8.0)),
          c.DRIVE_STATE, state)
    auth = CommandAuth("00" * 16)
    tagged = codec.drive_state(12, (1.0, 2.0), (3.0, 4.0), (0.1, 0.2), (5.0, 6.0), (7.0, 8.0),
                               auth)
    state.effort[2] = auth.state_tag(12, (1.0, 2.0, 0.1, 0.2, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0))
    _same(tagged, c.DRIVE_STATE, state)


@pytest.mark.parametrize("values", [[], [("k", "v")], [("a", ""), ("bcd", "efgh"), ("", "x")]])
@pytest.mark.parametrize("level", [0, 1, 2, 3])
def test_diagnostic_array_matches_rclpy(level, values):
    status = DiagnosticStatus(level=bytes([level]), name="epw_plant", message="running; ok",
                              hardware_id="epw-sil",
                              values=[KeyValue(key=k, value=v) for k, v in values])
    msg = DiagnosticArray(status=[status])
    msg.header.stamp.sec, msg.header.stamp.nanosec = 3, 5
    data = codec.diagnostic_array(3_000_000_005, level, "epw_plant", "running; ok", "epw-sil",
                                  values)
    _same(data, c.DIAGNOSTICS, msg)


def test_payloads_are_the_same_in_every_process(records):
    """rclpy's serializer leaves padding uninitialised (bytes differ between processes);
    the wire encoders do not."""
    code = (
        "import hashlib, sys; from epw_msgs_py import codec, convert as cv;"
        "m = cv.wheel_states(1, (1., 2.), (3., 4.), (5., 6.));"
        "print(hashlib.sha1(codec.plant_payloads.__module__.encode() +"
        " codec.reference_payloads(((1.,2.),(3.,4.),(5.,6.)),((1.,2.),(3.,4.),(5.,6.)),1,"
        "1000000,0.,0.,0.)[0] + codec.command_payloads(type('C',(),{'v_d':(1.,2.),"
        "'v_q':(3.,4.),'sigma':(5.,6.)})(), 3)[0]).hexdigest())"
    )
    outs = {subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           check=True).stdout for _ in range(2)}
    assert len(outs) == 1


def test_decoders_fast_and_slow_paths_agree(records):
    rec = records[42]
    t = rec.t_ns
    (_, ws), = [m for m in sm.plant_messages(rec.out, t) if m[0] == c.WHEEL_STATES]
    payloads = codec.plant_payloads(rec.out, t)
    fast = codec.decode_wheel_states(payloads[codec.PLANT_PAYLOAD_TOPICS.index(c.WHEEL_STATES)])
    slow = codec.decode_wheel_states(codec.serialize(ws))
    assert fast == slow == (t, rec.out.wheel_angle, rec.out.wheel_speed)
    # joint order reversed: the slow path reorders by name
    rev = cv.joint_state(t, tuple(reversed(c.WHEEL_JOINTS)), rec.out.wheel_angle[::-1],
                         rec.out.wheel_speed[::-1], rec.out.wheel_torque[::-1])
    assert codec.decode_wheel_states(codec.serialize(rev)) == fast
    args = (rec.ref0, rec.ref1, t, 1_000_000, 0.0, 0.0, 0.0)
    ref_msg = sm.reference_messages(*args)[0][1]
    assert (codec.decode_wheel_reference(codec.reference_payloads(*args)[0], 1_000_000)
            == codec.decode_wheel_reference(codec.serialize(ref_msg), 1_000_000)
            == (t, 1_000_000, rec.ref0, rec.ref1))
    # the drive state: fast path, slow path, and the slow path reordering by name
    o = rec.out
    want = (t, o.wheel_angle, o.wheel_speed, o.i_d, o.i_q)
    (_, st), = [m for m in sm.plant_messages(o, t) if m[0] == c.DRIVE_STATE]
    assert codec.decode_drive_state(payloads[0]) == codec.decode_drive_state(
        codec.serialize(st)) == want
    order = (3, 0, 2, 1)
    shuffled = cv.joint_state(t, [st.name[i] for i in order], [st.position[i] for i in order],
                              [st.velocity[i] for i in order], [st.effort[i] for i in order],
                              c.PROTOCOL)
    assert codec.decode_drive_state(codec.serialize(shuffled)) == want
    # the command: both motors and their tags in one message
    tags = (0.125, -0.375)
    cmd = codec.command_payloads(rec.cmd, t, tags)[0]
    want_cmd = (t, rec.cmd.v_d, rec.cmd.v_q, tags)
    assert codec.decode_drive_command(cmd) == want_cmd
    (_, cmd_msg), = [m for m in sm.command_messages(rec.cmd, t) if m[0] == c.DRIVE_COMMAND]
    cmd_msg.effort = list(tags)
    assert codec.decode_drive_command(codec.serialize(cmd_msg)) == want_cmd
    rev_cmd = cv.joint_state(t, c.MOTOR_JOINTS[::-1], rec.cmd.v_d[::-1], rec.cmd.v_q[::-1],
                             tags[::-1], c.PROTOCOL)
    assert codec.decode_drive_command(codec.serialize(rev_cmd)) == want_cmd


def test_decoders_reject_what_breaks_the_contract():
    with pytest.raises(ContractError, match="finite"):
        codec.decode_vector3_stamped(codec.vector3_stamped(0, math.nan, 1.0))
    with pytest.raises(ContractError, match="finite"):
        codec.decode_float64(codec.float64(math.inf), "steering_angle")
    with pytest.raises(ContractError, match="finite"):
        codec.decode_steering(codec.steering(1, math.inf))
    nan_out = type("O", (), {"wheel_angle": (math.nan, 0.0), "wheel_speed": (0.0, 0.0),
                             "wheel_torque": (0.0, 0.0), "rotor_angle": (0.0, 0.0),
                             "rotor_speed": (0.0, 0.0), "cem": (0.0, 0.0), "i_d": (0.0, 0.0),
                             "i_q": (0.0, 0.0), "pose": (0.0, 0.0, 0.0), "speed": 0.0,
                             "yaw_rate": 0.0, "grade": 0.0})()
    payloads = codec.plant_payloads(nan_out, 0)
    with pytest.raises(ContractError, match="finite"):
        codec.decode_wheel_states(payloads[codec.PLANT_PAYLOAD_TOPICS.index(c.WHEEL_STATES)])
    with pytest.raises(ContractError, match="finite"):
        codec.decode_drive_state(payloads[0])
    with pytest.raises(ContractError, match="finite"):  # a current too
        codec.decode_drive_state(codec.drive_state(0, (0.0, 0.0), (0.0, 0.0), (0.0, math.inf),
                                                   (0.0, 0.0)))
    # a NaN command is the drive's to act on (a controller fault), not a message to drop
    _, v_d, v_q, tags = codec.decode_drive_command(
        codec.drive_command(0, (math.nan, 0.0), (0.0, math.inf)))
    assert math.isnan(v_d[0]) and v_q == (0.0, math.inf) and tags == (0.0, 0.0)
    # another protocol version, other names, a short array: refused
    for names, frame, n in ((c.MOTOR_JOINTS, "epw_drive/1", 2), (c.MOTOR_JOINTS, "", 2),
                            (("right_motor", "rear_motor"), c.PROTOCOL, 2),
                            (c.MOTOR_JOINTS, c.PROTOCOL, 1)):
        msg = JointState(name=list(names), position=[1.0] * n, velocity=[2.0] * 2,
                         effort=[0.0] * 2)
        msg.header.frame_id = frame
        with pytest.raises(ContractError, match="frame_id|name|position"):
            codec.decode_drive_command(codec.serialize(msg))
    old = JointState(name=list(c.STATE_JOINTS), position=[0.0] * 4, velocity=[0.0] * 4,
                     effort=[0.0] * 4)
    with pytest.raises(ContractError, match="frame_id"):
        codec.decode_drive_state(codec.serialize(old))
    with pytest.raises(ContractError, match="name"):
        codec.decode_drive_state(codec.drive_command(0, (0.0, 0.0), (0.0, 0.0)))
    bad = JointTrajectory()
    bad.joint_names = ["a", "b"]
    with pytest.raises(ContractError, match="joint_names"):
        codec.decode_wheel_reference(codec.serialize(bad), 1_000_000)
    with pytest.raises(ContractError, match="not a valid"):
        codec.decode_wheel_states(b"\x00\x01\x00\x00\x01")


@pytest.mark.parametrize("k", [0, 57, 150])
def test_the_state_sent_first_is_the_state_of_the_sample(records, k):
    """The plant sends ``drive_state_payload`` before the rest of ``plant_payloads``: the
    same bytes as the payloads' first."""
    rec = records[k]
    t = rec.t_ns + 7
    assert codec.drive_state_payload(rec.out, t) == codec.plant_payloads(rec.out, t)[0]
    assert codec.drive_state_payload(rec.out, t) != codec.plant_payloads(rec.out, t + 1)[0]
