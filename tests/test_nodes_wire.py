"""The nodes' wire codecs (epw_msgs_py.codec) against step_msgs / convert, without middleware."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import pytest
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_msgs_py import convert as cv
from epw_msgs_py.errors import ContractError
from epw_sil import step_msgs as sm
from epw_sil.offline import run
from epw_sil.scenario import load_scenario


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
    pairs = list(zip(sm.plant_messages(rec.out, t), codec.plant_payloads(rec.out, t)))
    pairs += zip(sm.voltage_messages(rec.applied, t), codec.voltage_payloads(rec.applied, t))
    pairs += zip(sm.command_messages(rec.cmd, t), codec.command_payloads(rec.cmd, t))
    args = (rec.ref0, rec.ref1, t, 1_000_000, rec.delta_cmd, rec.delta, rec.delta_rate)
    pairs += zip(sm.reference_messages(*args), codec.reference_payloads(*args))
    assert len(pairs) == 14
    for (topic, msg), payload in pairs:
        _same(payload, topic, msg)


def test_small_encoders_match_convert():
    _same(codec.clock(3_000_000_001), c.CLOCK, cv.clock(3_000_000_001))
    _same(codec.float64(-0.25), c.STEERING_ANGLE, cv.float64(-0.25))
    _same(codec.twist_stamped(5, 1.5, -0.5), c.CMD_VEL, cv.twist_stamped(5, 1.5, -0.5))
    stats = JointState(name=list(c.PLANT_STATS_NAMES), position=[1.0, 2.0, 3.0, 4.0])
    stats.header.stamp.nanosec = 9
    _same(codec.plant_stats(9, 1, 2, 3, 4), c.PLANT_STATS, stats)
    assert codec.stamp_ns(codec.clock(3_000_000_001)) == 3_000_000_001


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
    fast = codec.decode_wheel_states(codec.plant_payloads(rec.out, t)[1])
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
    cmd = codec.command_payloads(rec.cmd, t)[0]
    assert codec.decode_vector3_stamped(cmd) == (t, rec.cmd.v_d[0], rec.cmd.v_q[0], 0.0)


def test_decoders_reject_what_breaks_the_contract():
    with pytest.raises(ContractError, match="finite"):
        codec.decode_vector3_stamped(codec.vector3_stamped(0, math.nan, 1.0))
    with pytest.raises(ContractError, match="finite"):
        codec.decode_float64(codec.float64(math.inf), "steering_angle")
    with pytest.raises(ContractError, match="finite"):
        codec.decode_wheel_states(codec.plant_payloads(
            type("O", (), {"wheel_angle": (math.nan, 0.0), "wheel_speed": (0.0, 0.0),
                           "wheel_torque": (0.0, 0.0), "rotor_angle": (0.0, 0.0),
                           "rotor_speed": (0.0, 0.0), "cem": (0.0, 0.0), "i_d": (0.0, 0.0),
                           "i_q": (0.0, 0.0), "pose": (0.0, 0.0, 0.0), "speed": 0.0,
                           "yaw_rate": 0.0, "grade": 0.0})(), 0)[1])
    bad = JointTrajectory()
    bad.joint_names = ["a", "b"]
    with pytest.raises(ContractError, match="joint_names"):
        codec.decode_wheel_reference(codec.serialize(bad), 1_000_000)
    with pytest.raises(ContractError, match="not a valid"):
        codec.decode_wheel_states(b"\x00\x01\x00\x00\x01")
