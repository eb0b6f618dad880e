"""The codec's readers (the analysis' decoders) and lengths agree with rclpy, byte layout by
layout."""

from __future__ import annotations

import math
import struct

import pytest
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Vector3, Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Header
from testdata import ENCODERS, sample_values
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from epw_msgs_py import codec as cdr
from epw_msgs_py import contract as c
from epw_msgs_py import convert as cv

FRAMES = ["", "a", "ab", "abc", "abcd", "abcde", "odom", "right_motor", "x" * 13]


def _stamp(msg) -> int:
    return cv.stamp_ns_of(msg)


def _reader_for(type_name: str):
    """The codec's reader of ``type_name`` (a fresh decoder where it keeps a layout)."""
    return {
        "rosgraph_msgs/msg/Clock": cdr.stamp_ns,
        "std_msgs/msg/Float64": cdr.read_float64,
        "geometry_msgs/msg/Vector3Stamped": cdr.read_vector3_stamped,
        "nav_msgs/msg/Odometry": cdr.read_odometry,
        "sensor_msgs/msg/JointState": cdr.JointStateDecoder(),
        "trajectory_msgs/msg/JointTrajectory": cdr.JointTrajectoryDecoder(),
    }.get(type_name)


def test_decoders_match_rclpy_on_every_contract_topic():
    for step in (0, 1, 7, 1234):
        for topic, values in sample_values(step).items():
            msg = ENCODERS[topic](*values)
            data = cdr.serialize(msg)
            type_name = f"{type(msg).__module__.split('.')[0]}/msg/{type(msg).__name__}"
            dec = _reader_for(type_name)
            if dec is None:
                continue
            back = deserialize_message(data, type(msg))
            got = dec(data)
            if isinstance(msg, Vector3Stamped):
                assert got == (_stamp(back), back.vector.x, back.vector.y, back.vector.z)
            elif isinstance(msg, JointState):
                assert got == (_stamp(back), tuple(back.name), tuple(back.position),
                               tuple(back.velocity), tuple(back.effort))
            elif isinstance(msg, JointTrajectory):
                assert got[:2] == (_stamp(back), tuple(back.joint_names))
                assert got[2] == [_point(p) for p in back.points]
            elif isinstance(msg, Odometry):
                assert got == cv.from_odometry(back)
            elif isinstance(msg, Float64):
                assert got == back.data
            else:  # Clock
                assert got == cv.from_clock(back)
            end = cdr.message_end(data, type_name)
            assert end is None or end == len(data), topic


def _point(p) -> tuple:
    return (tuple(p.positions), tuple(p.velocities), tuple(p.accelerations), tuple(p.effort),
            p.time_from_start.sec * 10**9 + p.time_from_start.nanosec)


@pytest.mark.parametrize("frame", FRAMES)
def test_vector3_stamped_alignment_for_every_frame_length(frame):
    msg = Vector3Stamped(header=Header(stamp=Time(sec=3, nanosec=999_999_999), frame_id=frame),
                         vector=Vector3(x=1.5, y=-2.25, z=math.pi))
    data = serialize_message(msg)
    assert cdr.read_vector3_stamped(data) == (3_999_999_999, 1.5, -2.25, math.pi)
    assert cdr.message_end(data, "geometry_msgs/msg/Vector3Stamped") == len(data)


def test_joint_state_shapes_and_cache():
    dec = cdr.JointStateDecoder()
    shapes = [
        (["right_wheel", "left_wheel"], [1.0, 2.0], [3.0, 4.0], [5.0, 6.0]),
        (["a"], [], [1.0], []),
        (["abcd", "e", "fgh"], [1.0, 2.0, 3.0], [], [7.0, 8.0, 9.0]),
        ([], [], [], []),
        (["right_wheel", "left_wheel"], [1.0, 2.0], [3.0, 4.0], [5.0, 6.0]),
    ]
    for frame in FRAMES[:5]:
        for names, p, v, e in shapes * 2:  # alternating shapes through one decoder
            msg = JointState(header=Header(stamp=Time(sec=1, nanosec=5), frame_id=frame),
                             name=names, position=p, velocity=v, effort=e)
            data = serialize_message(msg)
            want = (10**9 + 5, tuple(names), tuple(p), tuple(v), tuple(e))
            assert dec(data) == want
            assert dec(data) == want  # the cached shape
            assert cdr.JointStateDecoder()(data) == want
            # rclpy may leave estimate bytes after an empty float64[]; the end is exact
            end = cdr.message_end(data, "sensor_msgs/msg/JointState")
            assert end == len(cdr.serialize(msg)) <= len(data)
            assert deserialize_message(data[:end], JointState) == msg


def test_joint_state_same_names_other_values_use_cache():
    dec = cdr.JointStateDecoder()
    for k in range(5):
        msg = cv.wheel_states(k * 1000, (k, -k), (0.5 * k, 1.0), (k * 1e-3, 2.0))
        got = dec(cdr.serialize(msg))
        assert got == (k * 1000, ("right_wheel", "left_wheel"), (k, -k), (0.5 * k, 1.0),
                       (k * 1e-3, 2.0))


def test_joint_trajectory_points_and_durations():
    dec = cdr.JointTrajectoryDecoder()
    for frame in FRAMES[:6]:
        for npts in (0, 1, 2, 3):
            pts = [
                JointTrajectoryPoint(
                    positions=[float(i), 2.0 * i][: (i % 3)], velocities=[1.0, 2.0],
                    accelerations=[] if i % 2 else [0.5], effort=[9.0] * (i % 2),
                    time_from_start=Duration(sec=i, nanosec=1000 * i),
                )
                for i in range(npts)
            ]
            msg = JointTrajectory(header=Header(stamp=Time(sec=2, nanosec=7), frame_id=frame),
                                  joint_names=["j1", "joint_two"], points=pts)
            data = serialize_message(msg)
            back = deserialize_message(data, JointTrajectory)
            want = (2 * 10**9 + 7, ("j1", "joint_two"), [_point(p) for p in back.points])
            assert dec(data) == want
            assert dec(data) == want
            end = cdr.message_end(data, "trajectory_msgs/msg/JointTrajectory")
            assert end == len(cdr.serialize(msg)) <= len(data)
            assert deserialize_message(data[:end], JointTrajectory) == back


def test_odometry_frames_and_yaw():
    for frame in FRAMES[:5]:
        for child in FRAMES[:5]:
            msg = cv.odometry(123, 1.25, -0.5, -2.5, 2.3, 0.01)
            msg.header.frame_id = frame
            msg.child_frame_id = child
            data = serialize_message(msg)
            t, x, y, yaw, v, w = cdr.read_odometry(data)
            assert (t, x, y, v, w) == (123, 1.25, -0.5, 2.3, 0.01)
            assert yaw == pytest.approx(-2.5, abs=1e-12)
            assert cdr.message_end(data, "nav_msgs/msg/Odometry") == len(data)


@pytest.fixture(scope="module")
def short_run_bag(tmp_path_factory):
    """A 0.3 s simulated run with a grade and a steering change inside it."""
    from epw_sil.cli import simulate

    d = tmp_path_factory.mktemp("cdr")
    scn = d / "short.yaml"
    scn.write_text("duration: 0.3\ngrade:\n  points: [[0.0, 0.0], [0.2, 0.05]]\n"
                   "steering:\n  points_deg: [[0.05, 0.0], [0.25, 5.0]]\n")
    assert simulate.main(["--scenario", str(scn), "--out", str(d / "bag"), "--quiet"]) == 0
    return d / "bag"


def test_real_bag_messages(short_run_bag):
    """Every message of a simulated run decodes to what rclpy gives."""
    from epw_bag.opener import open_bag

    with open_bag(short_run_bag) as bag:
        decs = {n: _reader_for(t.type) for n, t in bag.topics.items()}
        checked = 0
        for topic, _lt, data in bag.messages():
            dec = decs[topic]
            if dec is None:
                continue
            msg = cv.deserialize(data, bag.topics[topic].type)
            got = dec(data)
            if isinstance(msg, JointState):
                assert got == (_stamp(msg), tuple(msg.name), tuple(msg.position),
                               tuple(msg.velocity), tuple(msg.effort))
            elif isinstance(msg, Vector3Stamped):
                assert got == cv.from_vector3_stamped(msg)
            elif isinstance(msg, JointTrajectory):
                assert got[2] == [_point(p) for p in msg.points]
            elif isinstance(msg, Odometry):
                assert got == cv.from_odometry(msg)
            checked += 1
        assert checked > 3000


def test_big_endian_vector3_stamped():
    frame = b"ab\x00"
    body = struct.pack(">iII", 5, 6, len(frame)) + frame
    body += b"\x00" * (-len(body) % 8) + struct.pack(">3d", 1.0, 2.0, 3.0)
    data = b"\x00\x00\x00\x00" + body
    assert cdr.read_vector3_stamped(data) == (5 * 10**9 + 6, 1.0, 2.0, 3.0)
    assert cdr.read_float64(b"\x00\x00\x00\x00" + struct.pack(">d", 2.5)) == 2.5


def test_bad_buffers_raise_cdr_error():
    data = cdr.serialize(cv.wheel_states(1, (1.0, 2.0), (3.0, 4.0), (5.0, 6.0)))
    for bad in (b"", b"\x00\x01", data[:20], data[: len(data) - 9]):
        with pytest.raises(cdr.CdrError):
            cdr.JointStateDecoder()(bad)
    with pytest.raises(cdr.CdrError, match="not plain CDR"):
        cdr.read_vector3_stamped(b"\x00\x03\x00\x00" + bytes(40))
    with pytest.raises(cdr.CdrError):
        cdr.read_vector3_stamped(cdr.serialize(cv.vector3_stamped(1, 1.0, 2.0))[:30])
    ref = cdr.serialize(cv.wheel_reference(1, 10, *[(1.0, 2.0)] * 6))
    with pytest.raises(cdr.CdrError):
        cdr.JointTrajectoryDecoder()(ref[:60])
    # a cached shape does not accept a shorter buffer of the same prefix
    dec = cdr.JointStateDecoder()
    dec(data)
    with pytest.raises(cdr.CdrError):
        dec(data[:-8])
    assert issubclass(cdr.CdrError, ValueError)


def test_serialize_cuts_rclpy_trailing_bytes_exactly():
    """rclpy's estimate counts alignment for an empty float64[]: the bytes after the message
    are cut, and only there; the structure walk agrees with rclpy on the rest."""
    msg = JointState(header=Header(stamp=Time(sec=1, nanosec=2), frame_id="a"), name=["j"],
                     position=[1.0], velocity=[], effort=[])
    raw = serialize_message(msg)
    data = cdr.serialize(msg)
    assert len(data) < len(raw) and raw.startswith(data)
    assert cdr.message_end(raw, "sensor_msgs/msg/JointState") == len(data)
    assert deserialize_message(data, JointState) == msg
    full = cv.wheel_states(1, (1.0, 2.0), (3.0, 4.0), (5.0, 6.0))
    assert cdr.serialize(full) == serialize_message(full)  # nothing to cut
    traj = cv.wheel_reference(1, 10, *[(1.0, 2.0)] * 6)  # empty effort in both points
    data = cdr.serialize(traj)
    assert len(data) < len(serialize_message(traj))
    assert deserialize_message(data, JointTrajectory) == traj


def test_fixed_length_and_unknown_types():
    from rosgraph_msgs.msg import Clock

    assert cdr.fixed_length(Float64) == 12 == len(cdr.float64(1.0))
    assert cdr.fixed_length(Clock) == 12 == len(cdr.clock(5))
    for variable in (Vector3Stamped, JointState, Odometry):
        assert cdr.fixed_length(variable) is None
    assert cdr.message_end(cdr.clock(5), "no_such_pkg/msg/Thing") is None
    with pytest.raises(cdr.CdrError):
        cdr.message_end(cdr.vector3_stamped(1, 1.0, 2.0)[:30], "geometry_msgs/msg/Vector3Stamped")


def test_stamp_reader_and_layout_tolerance():
    """One stamp reader for every stamped type (either byte order); the contract decoders'
    layouts ignore bytes after the message, as rclpy's deserializer does."""
    assert cdr.stamp_ns(cdr.clock(3_000_000_001)) == 3_000_000_001
    assert cdr.stamp_parts(cdr.vector3_stamped(2_000_000_005, 0.0, 0.0)) == (2, 5)
    assert cdr.stamp_ns(b"\x00\x00\x00\x00" + struct.pack(">iI", 7, 8)) == 7 * 10**9 + 8
    for bad in (b"", b"\x00\x01\x00\x00\x01", b"\x00\x03\x00\x00" + bytes(8)):
        with pytest.raises(cdr.CdrError):
            cdr.stamp_ns(bad)
    data = cdr.plant_payloads(type("O", (), {
        "wheel_angle": (1.0, 2.0), "wheel_speed": (3.0, 4.0), "wheel_torque": (5.0, 6.0),
        "rotor_angle": (0.0, 0.0), "rotor_speed": (0.0, 0.0), "cem": (0.0, 0.0),
        "i_d": (0.5, 0.25), "i_q": (7.0, 8.0), "pose": (0.0, 0.0, 0.0), "speed": 0.0,
        "yaw_rate": 0.0, "grade": 0.0})(), 7)
    state, wheels = (data[cdr.PLANT_PAYLOAD_TOPICS.index(t)]
                     for t in (c.DRIVE_STATE, c.WHEEL_STATES))
    want = (7, (1.0, 2.0), (3.0, 4.0))
    assert cdr.decode_wheel_states(wheels) == cdr.decode_wheel_states(wheels + bytes(4)) == want
    want_state = (7, (1.0, 2.0), (3.0, 4.0), (0.5, 0.25), (7.0, 8.0))
    assert cdr.decode_drive_state(state) == cdr.decode_drive_state(state + bytes(4)) == want_state
    assert cdr.decode_vector3_stamped(cdr.vector3_stamped(9, 1.0, 2.0) + b"\x07") == (
        9, 1.0, 2.0, 0.0)


def test_learned_shape_ignores_padding_bytes():
    """rclpy leaves padding uninitialized: a later message of the same shape with other
    padding bytes takes the learned layout, without learning it again."""
    msg = JointState(header=Header(stamp=Time(sec=1, nanosec=5), frame_id=""),
                     name=["a", "bcd"], position=[1.0, 2.0], velocity=[3.0], effort=[])
    data = cdr.serialize(msg)
    dec = cdr.JointStateDecoder()
    want = (10**9 + 5, ("a", "bcd"), (1.0, 2.0), (3.0,), ())
    assert dec(data) == want
    layout = dec.layout
    # the 3 bytes after frame_id's NUL (offset 17) and the 2 after "a\0" are padding
    other = bytearray(data)
    other[17:20] = b"\xff\xfe\xfd"
    other[30:32] = b"\xaa\xbb"
    assert layout.match(bytes(other)) is not None
    assert dec(bytes(other)) == want and dec.layout is layout
    assert deserialize_message(bytes(other), JointState) == msg
