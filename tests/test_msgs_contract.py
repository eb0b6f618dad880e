"""The topic contract, the converters and the message definitions."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest
import yaml
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from testdata import ENCODERS, sample_values

from epw_bag import metadata_yaml as _yaml
from epw_msgs_py import codec, contract, convert, msgdefs
from epw_msgs_py.errors import ContractError, DefinitionError

SHARE = Path(sys.prefix) / "share"

TABLE = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/epw/wheel_states": "sensor_msgs/msg/JointState",
    "/epw/motor_states": "sensor_msgs/msg/JointState",
    "/epw/right_motor/current": "geometry_msgs/msg/Vector3Stamped",
    "/epw/left_motor/current": "geometry_msgs/msg/Vector3Stamped",
    "/epw/right_motor/voltage": "geometry_msgs/msg/Vector3Stamped",
    "/epw/left_motor/voltage": "geometry_msgs/msg/Vector3Stamped",
    "/epw/drive/state": "sensor_msgs/msg/JointState",
    "/epw/drive/cmd_voltage": "sensor_msgs/msg/JointState",
    "/epw/wheel_reference": "trajectory_msgs/msg/JointTrajectory",
    "/epw/steering_angle": "sensor_msgs/msg/JointState",
    "/epw/steering_state": "geometry_msgs/msg/Vector3Stamped",
    "/epw/odom": "nav_msgs/msg/Odometry",
    "/epw/cmd_vel": "geometry_msgs/msg/TwistStamped",
    "/epw/sliding_surface": "geometry_msgs/msg/Vector3Stamped",
    "/epw/grade": "geometry_msgs/msg/Vector3Stamped",
}


def _json_hash(type_name: str) -> str:
    pkg, ns, name = type_name.split("/")
    doc = json.loads((SHARE / pkg / ns / f"{name}.json").read_text())
    return next(h["hash_string"] for h in doc["type_hashes"] if h["type_name"] == type_name)


# --- contract ---------------------------------------------------------------------------


def test_contract_lists_exactly_the_table() -> None:
    assert {n: s.type_name for n, s in contract.TOPICS.items()} == TABLE
    for name, spec in contract.TOPICS.items():
        assert spec.name == name and spec.meaning
        assert convert.message_class(spec.type_name) is spec.msg_class
        assert spec.type_hash == _json_hash(spec.type_name)
    assert contract.WHEEL_JOINTS == ("right_wheel", "left_wheel")
    assert contract.MOTOR_JOINTS == ("right_motor", "left_motor")
    assert contract.STATE_JOINTS == ("right_wheel", "left_wheel", "right_motor_current",
                                     "left_motor_current")
    assert contract.PROTOCOL == "epw_drive/3"
    assert contract.COMMAND_TOPICS == {"/epw/drive/cmd_voltage"}
    assert contract.CONTROL_TOPICS == {"/clock", "/epw/drive/state", "/epw/drive/cmd_voltage",
                                       "/epw/wheel_reference"}
    assert (contract.ODOM_FRAME, contract.BASE_FRAME) == ("odom", "base_link")
    assert contract.topic(contract.ODOM) is contract.TOPICS["/epw/odom"]
    with pytest.raises(ContractError, match="not a contract topic"):
        contract.topic("/epw/nope")


@pytest.mark.parametrize("name", sorted(TABLE))
def test_qos_is_reliable_keep_last_deep_and_latched_but_for_operator_inputs(name: str) -> None:
    spec = contract.topic(name)
    q = spec.qos
    assert q.reliability == ReliabilityPolicy.RELIABLE
    inputs = (contract.STEERING_ANGLE, contract.CMD_VEL)
    want = DurabilityPolicy.VOLATILE if name in inputs else DurabilityPolicy.TRANSIENT_LOCAL
    assert q.durability == want
    assert q.history == HistoryPolicy.KEEP_LAST
    assert q.depth >= 1000
    assert spec.qos is not q  # a fresh profile each time: callers may change theirs


def test_offered_qos_profiles_in_rosbag2_v9_form() -> None:
    (p,) = contract.topic(contract.WHEEL_STATES).offered_qos_profiles
    inf = {"sec": 9223372036, "nsec": 854775807}
    assert p == {
        "history": "keep_last", "depth": 1000, "reliability": "reliable",
        "durability": "transient_local", "deadline": inf, "lifespan": inf,
        "liveliness": "automatic", "liveliness_lease_duration": inf,
        "avoid_ros_namespace_conventions": False,
    }
    assert list(p) == [
        "history", "depth", "reliability", "durability", "deadline", "lifespan",
        "liveliness", "liveliness_lease_duration", "avoid_ros_namespace_conventions",
    ]
    # explicit durations are kept; maps pass through; several profiles stay a list
    from rclpy.duration import Duration

    q = QoSProfile(depth=5, deadline=Duration(seconds=1.5))
    two = contract.offered_qos_profiles([q, p])
    assert two[0]["deadline"] == {"sec": 1, "nsec": 500_000_000} and two[1] == p
    back = contract.qos_from_profile(p)
    assert contract.offered_qos_profiles(back) == [p] and back.depth == 1000
    with pytest.raises(ContractError, match="lacks keys"):
        contract.offered_qos_profiles([{"history": "keep_last"}])


def test_old_integer_qos_policies_are_named() -> None:
    old = {"history": 3, "depth": 0, "reliability": 1, "durability": 2, "liveliness": 1}
    assert contract.normalize_profile(old) == {
        "history": "unknown", "depth": 0, "reliability": "reliable", "durability": "volatile",
        "liveliness": "automatic",
    }


# --- converters -------------------------------------------------------------------------

DECODERS = {
    contract.WHEEL_STATES: convert.from_wheel_states,
    contract.MOTOR_STATES: convert.from_motor_states,
    contract.WHEEL_REFERENCE: convert.from_wheel_reference,
    contract.ODOM: convert.from_odometry,
    contract.CMD_VEL: convert.from_twist_stamped,
}


@pytest.mark.parametrize("topic", sorted(TABLE))
def test_every_converter_round_trips_through_cdr(topic: str) -> None:
    spec = contract.topic(topic)
    for step in (0, 1, 1234, 987_654):
        values = sample_values(step)[topic]
        msg = ENCODERS[topic](*values)
        assert isinstance(msg, spec.msg_class)
        back = convert.deserialize(codec.serialize(msg), spec.type_name)
        assert back == msg
        if topic in DECODERS:
            decoded = DECODERS[topic](back)
            if topic == contract.ODOM:  # yaw comes back wrapped to (-pi, pi]
                assert decoded[:3] + decoded[4:] == values[:3] + values[4:]
                assert math.remainder(decoded[3] - values[3], math.tau) == pytest.approx(0)
            else:
                assert decoded == values
        elif topic in (contract.DRIVE_STATE, contract.DRIVE_COMMAND):
            _, names, pos, vel, eff, frame = values
            assert frame == contract.PROTOCOL == back.header.frame_id
            assert convert.from_named_arrays(back, names) == (*pos, *vel, *eff)
            back.name = list(reversed(back.name))  # by name, in any order on the wire
            assert convert.from_named_arrays(back, names) == (
                *pos[::-1], *vel[::-1], *eff[::-1])
        elif spec.type_name == "geometry_msgs/msg/Vector3Stamped":
            assert convert.from_vector3_stamped(back) == values
        elif topic == contract.CLOCK:
            assert convert.from_clock(back) == values[0] == convert.stamp_ns_of(back)
        elif topic == contract.STEERING_ANGLE:
            assert convert.from_steering(back) == values
        else:
            assert convert.from_float64(back) == values[0]
        if hasattr(back, "header"):
            assert convert.stamp_ns_of(back) == values[0]


def test_header_stamps_and_frames() -> None:
    ns = 12 * 10**9 + 345
    m = convert.vector3_stamped(ns, 1.0, 2.0, frame_id="x")
    assert (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id) == (12, 345, "x")
    o = convert.odometry(ns, 1.0, 2.0, math.pi / 2, 0.5, 0.1)
    assert (o.header.frame_id, o.child_frame_id) == ("odom", "base_link")
    q = o.pose.pose.orientation
    assert (q.x, q.y, q.z, q.w) == pytest.approx((0, 0, math.sqrt(0.5), math.sqrt(0.5)))
    assert (o.twist.twist.linear.x, o.twist.twist.angular.z) == (0.5, 0.1)
    assert convert.twist_stamped(ns, 1.0, 0.0).header.frame_id == "base_link"
    r = convert.wheel_reference(ns, 1_000_000, (1, 2), (3, 4), (5, 6), (7, 8), (9, 10), (11, 12))
    assert r.joint_names == ["right_wheel", "left_wheel"]
    assert [(p.time_from_start.sec, p.time_from_start.nanosec) for p in r.points] == [
        (0, 0), (0, 1_000_000)
    ]
    assert list(r.points[1].velocities) == [9.0, 10.0]
    assert convert.clock(ns).clock.sec == 12


def test_decoders_order_by_joint_name() -> None:
    m = convert.joint_state(5, ["left_wheel", "right_wheel"], [1.0, 2.0], [3.0, 4.0], [5.0, 6.0])
    assert convert.from_wheel_states(m) == (5, (2.0, 1.0), (4.0, 3.0), (6.0, 5.0))
    r = convert.wheel_reference(5, 10, (1, 2), (3, 4), (5, 6), (7, 8), (9, 10), (11, 12))
    r.joint_names = ["left_wheel", "right_wheel"]
    assert convert.from_wheel_reference(r)[2:5] == ((2.0, 1.0), (4.0, 3.0), (6.0, 5.0))


def _error(fn, *args, **kw) -> ContractError:  # type: ignore[no-untyped-def]
    with pytest.raises(ContractError) as info:
        fn(*args, **kw)
    assert isinstance(info.value, ValueError)
    return info.value


def test_validation_errors_name_field_value_and_rule() -> None:
    e = _error(convert.wheel_states, 1, (1.0, float("nan")), (0.0, 0.0), (0.0, 0.0))
    assert (e.field, e.rule) == ("position[1]", "must be finite (no NaN or inf)")
    assert "position[1]=nan" in str(e)
    e = _error(convert.motor_states, 1, (0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0))
    assert e.field == "velocity" and "pair" in e.rule and "(0.0, 0.0, 0.0)" in str(e)
    e = _error(convert.vector3_stamped, 1, 1.0, float("inf"))
    assert (e.field, e.value) == ("y", float("inf"))
    e = _error(convert.vector3_stamped, -5, 1.0, 2.0)
    assert e.field == "stamp_ns" and e.value == -5 and "[0," in e.rule
    e = _error(convert.clock, 1.5)
    assert e.field == "stamp_ns" and "integer" in e.rule
    e = _error(convert.float64, "abc")
    assert e.field == "data" and e.rule == "must be a real number"
    e = _error(convert.wheel_reference, 1, 0, (0, 0), (0, 0), (0, 0), (0, 0), (0, 0), (0, 0))
    assert e.field == "dt_ns" and "positive" in e.rule
    e = _error(convert.joint_state, 1, ["a", "a"], [1.0, 2.0], [1.0, 2.0], [1.0, 2.0])
    assert e.field == "name" and "unique" in e.rule
    e = _error(convert.joint_state, 1, ["a", "b"], [1.0], [1.0, 2.0], [1.0, 2.0])
    assert e.field == "position" and "exactly 2" in e.rule
    e = _error(convert.twist_stamped, 1, 1.0, float("-inf"))
    assert e.field == "angular.z"
    e = _error(convert.odometry, 1, 0.0, 0.0, float("nan"), 0.0, 0.0)
    assert e.field == "yaw"


def test_decoder_validation() -> None:
    m = convert.joint_state(5, ["right_wheel", "rear_wheel"], [1.0, 2.0], [3.0, 4.0], [5.0, 6.0])
    e = _error(convert.from_wheel_states, m)
    assert e.field == "name" and "['right_wheel', 'left_wheel']" in e.rule
    assert "rear_wheel" in str(e)
    m = convert.wheel_states(5, (1.0, 2.0), (3.0, 4.0), (5.0, 6.0))
    m.effort = [1.0]
    assert _error(convert.from_wheel_states, m).field == "effort"
    m.effort = [1.0, math.nan]
    assert "finite" in _error(convert.from_wheel_states, m).rule
    r = convert.wheel_reference(5, 10, (1, 2), (3, 4), (5, 6), (7, 8), (9, 10), (11, 12))
    r.points = r.points[:1]
    assert _error(convert.from_wheel_reference, r).field == "points"
    r = convert.wheel_reference(5, 10, (1, 2), (3, 4), (5, 6), (7, 8), (9, 10), (11, 12))
    r.points[1].time_from_start.nanosec = 0
    assert "later" in _error(convert.from_wheel_reference, r).rule
    f = convert.steering(0, 0.0)
    f.position = [math.nan]
    assert _error(convert.from_steering, f).field == "steering_angle"
    f.name = ["wheel"]
    assert _error(convert.from_steering, f).field == "name"
    assert _error(convert.stamp_ns_of, convert.float64(0.0)).field == "header"


def test_numpy_inputs_are_accepted() -> None:
    np = pytest.importorskip("numpy")
    m = convert.wheel_states(np.int64(7), np.array([1.0, 2.0]), (np.float32(3.0), 4), [5, 6])
    back = convert.deserialize(codec.serialize(m), "sensor_msgs/msg/JointState")
    assert convert.from_wheel_states(back) == (7, (1.0, 2.0), (3.0, 4.0), (5.0, 6.0))


def test_message_class_and_serialization_helpers() -> None:
    from std_msgs.msg import Float64

    assert convert.message_class("std_msgs/msg/Float64") is Float64
    assert convert.message_class("std_msgs/Float64") is Float64
    with pytest.raises(DefinitionError, match="no Python message class"):
        convert.message_class("std_msgs/msg/Nope")
    with pytest.raises(DefinitionError, match="not of the form"):
        convert.message_class("Float64")
    data = codec.serialize(Float64(data=2.5))
    assert convert.deserialize(data, "std_msgs/msg/Float64").data == 2.5


# --- message definitions ----------------------------------------------------------------


def test_full_definition_is_rosbag2_concatenation() -> None:
    enc, text = msgdefs.full_definition("nav_msgs/msg/Odometry")
    assert enc == "ros2msg"
    odom = (SHARE / "nav_msgs/msg/Odometry.msg").read_text()
    assert text.startswith(odom + "\n" + "=" * 80 + "\nMSG: geometry_msgs/PoseWithCovariance\n")
    sections = [ln[5:] for ln in text.splitlines() if ln.startswith("MSG: ")]
    assert sections == [
        "geometry_msgs/PoseWithCovariance", "geometry_msgs/Pose", "geometry_msgs/Point",
        "geometry_msgs/Quaternion", "geometry_msgs/TwistWithCovariance", "geometry_msgs/Twist",
        "geometry_msgs/Vector3", "std_msgs/Header", "builtin_interfaces/Time",
    ]
    # every section is the verbatim .msg text, comments included
    parts = text.split("\n" + "=" * 80 + "\n")
    assert parts[0] == odom
    for part in parts[1:]:
        head, body = part.split("\n", 1)
        pkg, name = head[5:].split("/")
        assert body == (SHARE / pkg / "msg" / f"{name}.msg").read_text()
    # same-package dependencies are qualified with the referencing package
    _, traj = msgdefs.full_definition("trajectory_msgs/msg/JointTrajectory")
    assert "MSG: trajectory_msgs/JointTrajectoryPoint\n" in traj
    assert traj.count("MSG: builtin_interfaces/Time\n") == 1
    _, clock = msgdefs.full_definition("rosgraph_msgs/msg/Clock")
    assert clock.endswith("MSG: builtin_interfaces/Time\n" + (
        SHARE / "builtin_interfaces/msg/Time.msg").read_text())


def test_definition_errors() -> None:
    with pytest.raises(DefinitionError, match="no .msg or .idl"):
        msgdefs.full_definition("std_msgs/msg/NoSuchType")
    with pytest.raises(DefinitionError):
        msgdefs.full_definition("not a type")
    assert msgdefs.type_hash("std_msgs/msg/NoSuchType") == ""
    assert msgdefs.type_hash("nav_msgs/msg/Odometry") == _json_hash("nav_msgs/msg/Odometry")


def test_yaml_emitter_block_style_in_order_and_parses_back() -> None:
    doc = {"a": {"b": [{"c": 1, "d": {"e": ""}}], "f": [], "g": None, "h": "2024_x", "i": True,
                 "j": "yes", "k": "1_000", "l": 2**63 - 1}}
    text = _yaml.dump(doc)
    assert text == (
        "a:\n  b:\n    - c: 1\n      d:\n        e: ''\n  f: []\n  g: ~\n"
        "  h: 2024_x\n  i: true\n  j: 'yes'\n  k: '1_000'\n  l: 9223372036854775807"
    )
    assert yaml.safe_load(text) == doc
    qos = _yaml.dump(contract.topic(contract.ODOM).offered_qos_profiles)
    assert qos.startswith("- history: keep_last\n  depth: 1000\n  reliability: reliable\n")
    assert yaml.safe_load(qos) == contract.topic(contract.ODOM).offered_qos_profiles
