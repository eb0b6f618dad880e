"""The operator inputs' checks (:mod:`epw_live.inputs`) and the gate's handshake rule
(:mod:`epw_live.gate`), pure: no middleware, no sockets."""

from __future__ import annotations

import json
import struct

import pytest

from epw_live.gate import GATE_CHANNEL_ID, RefusedError, check_handshake, gate_frame
from epw_live.inputs import (
    GATE_TOPIC,
    ClientInputs,
    check_drive,
    check_steer,
    decode_input,
    decode_twist,
)
from epw_live.registry import LiveError
from epw_msgs_py import codec
from epw_msgs_py import contract as c

TWIST = "geometry_msgs/msg/Twist"


def twist(v: float, w: float, big: bool = False) -> bytes:
    if big:
        return b"\x00\x00\x00\x00" + struct.pack(">6d", v, 0, 0, 0, 0, w)
    return b"\x00\x01\x00\x00" + struct.pack("<6d", v, 0, 0, 0, 0, w)


def test_the_checks_name_the_field_the_value_and_the_range():
    assert check_steer(0.25) == 0.25 and check_steer(-1) == -1.0
    assert check_drive(1, -0.5) == (1.0, -0.5)
    for bad in (float("nan"), 1.5, True, "0.1"):
        with pytest.raises(LiveError, match=r"delta=.*must be a finite number in \[-1.0, 1.0\]"):
            check_steer(bad)
    with pytest.raises(LiveError, match=r"linear.x=6.0: must be a finite number in \[-5, 5\]"):
        check_drive(6.0, 0.0)
    with pytest.raises(LiveError, match=r"angular.z=inf"):
        check_drive(0.0, float("inf"))


def test_inputs_decode_twist_twist_stamped_and_float64():
    assert decode_twist(twist(1.0, 0.5)) == (1.0, 0.5)
    assert decode_twist(twist(-0.3, 0.2, big=True)) == (-0.3, 0.2)
    with pytest.raises(LiveError, match="not a CDR geometry_msgs/Twist"):
        decode_twist(b"\x00\x01\x00\x00" + bytes(8))
    assert decode_input(c.CMD_VEL, TWIST, twist(1.0, 0.5)) == ("drive", (1.0, 0.5), "Foxglove")
    assert decode_input(c.CMD_VEL, "geometry_msgs/msg/TwistStamped",
                        codec.twist_stamped(0, 0.7, -0.1)) == ("drive", (0.7, -0.1), "Foxglove")
    assert decode_input(c.STEERING_ANGLE, "std_msgs/msg/Float64",
                        codec.float64(0.1)) == ("steer", 0.1, "Foxglove")
    with pytest.raises(LiveError, match="delta=2.0"):
        decode_input(c.STEERING_ANGLE, "std_msgs/msg/Float64", codec.float64(2.0))
    with pytest.raises(LiveError, match=r"/epw/steering_angle: "):
        decode_input(c.STEERING_ANGLE, "std_msgs/msg/Float64", b"\x00\x01")
    # the contract's steering message (a client's own stamp and tag are not used: the
    # bridge signs what it publishes)
    js = c.TOPICS[c.STEERING_ANGLE].type_name
    assert decode_input(c.STEERING_ANGLE, js, codec.steering(5, -0.2)) == (
        "steer", -0.2, "Foxglove")
    with pytest.raises(LiveError, match="delta=2.0"):
        decode_input(c.STEERING_ANGLE, js, codec.steering(5, 2.0))


class _Publisher:
    def __init__(self) -> None:
        self.sent: list[bytes] = []

    def publish(self, data: bytes) -> None:
        self.sent.append(data)


class _Node:
    """What LiveBridge uses of an rclpy node, recording what it publishes."""

    def __init__(self) -> None:
        self.pubs: dict[str, _Publisher] = {}

    def create_publisher(self, _cls, name: str, _qos) -> _Publisher:
        return self.pubs.setdefault(name, _Publisher())

    def create_client(self, *_a):
        return None

    def create_timer(self, *_a):
        return None

    def get_logger(self):
        return type("L", (), {"info": lambda *a, **k: None,
                              "warning": lambda *a, **k: None})()


def test_the_bridge_signs_the_operator_inputs_with_the_runs_key():
    from epw_live.bridge import LiveBridge
    from epw_msgs_py.auth import AuthError, CommandAuth

    auth = CommandAuth("12" * 16)
    node = _Node()
    bridge = LiveBridge(node, {}, foxglove=False, hub=None, wheel_radius=None, auth=auth)
    bridge.steer(0.25, "test")
    bridge.steer(0.25, "test")
    bridge.drive(1.0, -0.5, "test")
    (s1, s2), (v,) = node.pubs[c.STEERING_ANGLE].sent, node.pubs[c.CMD_VEL].sent
    t1, d1 = codec.decode_steering(s1, auth)
    t2, _ = codec.decode_steering(s2, auth)
    assert d1 == 0.25 and t2 > t1 > 0  # signed, stamps strictly increasing
    t3, vel, yaw = codec.decode_twist_stamped(v, auth)
    assert (vel, yaw) == (1.0, -0.5) and t3 > t2
    with pytest.raises(AuthError):
        codec.decode_steering(s1, CommandAuth("34" * 16))
    plain = _Node()  # no key: untagged; cmd_vel stamped 0 ("now")
    bridge = LiveBridge(plain, {}, foxglove=False, hub=None, wheel_radius=None)
    bridge.drive(1.0, 0.0)
    assert codec.decode_twist_stamped(plain.pubs[c.CMD_VEL].sent[0])[0] == 0


def test_client_channels_need_the_gate_an_input_topic_and_a_schema():
    inputs = ClientInputs("s3cret")
    assert "not let in by the gate" in inputs.advertise(1, 3, c.CMD_VEL, "cdr", TWIST)
    assert "wrong secret" in inputs.advertise(1, 9, GATE_TOPIC + "guess", "json", "epw_gate")
    assert not inputs.allowed(1)
    assert inputs.advertise(1, 9, GATE_TOPIC + "s3cret", "json", "epw_gate") is None
    assert inputs.allowed(1) and not inputs.allowed(2)
    assert "not an operator input" in inputs.advertise(1, 4, c.DRIVE_COMMAND, "cdr",
                                                       "sensor_msgs/msg/JointState")
    assert "must be one of" in inputs.advertise(1, 5, c.CMD_VEL, "json", TWIST)
    assert inputs.advertise(1, 3, c.CMD_VEL, "cdr", TWIST) is None
    assert inputs.message(1, 3, twist(1.0, 0.5)) == ("drive", (1.0, 0.5), "Foxglove")
    assert "linear.x=9.0" in inputs.message(1, 3, twist(9.0, 0.0))
    assert "not an accepted input channel" in inputs.message(2, 3, twist(1.0, 0.5))
    assert inputs.accepted["drive"] == 1
    assert inputs.refused == {"not_admitted": 1, "gate": 1, "topic": 1, "schema": 1,
                              "value": 1, "channel": 1}
    inputs.unadvertise(1, 9)  # the gate's channel gone: the client is gone
    assert not inputs.allowed(1)
    assert "not an accepted input channel" in inputs.message(1, 3, twist(1.0, 0.5))
    open_inputs = ClientInputs(None)  # no gate: --read-only never builds one; tests do
    assert open_inputs.allowed(7)
    assert open_inputs.advertise(7, 1, c.STEERING_ANGLE, "cdr", "std_msgs/msg/Float64") is None


def head(path: str = "/", **headers: str) -> bytes:
    lines = [f"GET {path} HTTP/1.1", "Host: 10.0.0.2:8765", "Upgrade: websocket",
             "Connection: Upgrade", "Sec-WebSocket-Protocol: foxglove.sdk.v1",
             *(f"{k.replace('_', '-')}: {v}" for k, v in headers.items()), "", ""]
    return "\r\n".join(lines).encode()


ORIGINS = ("https://app.foxglove.dev",)


def test_the_handshake_needs_an_allowed_origin_and_the_token():
    out = check_handshake(head("/?token=tok&x=1"), token="tok", origins=ORIGINS)
    assert out.startswith(b"GET /?x=1 HTTP/1.1\r\n") and b"tok" not in out
    assert out.endswith(b"\r\n\r\n") and b"Sec-WebSocket-Protocol: foxglove.sdk.v1" in out
    out = check_handshake(head(Authorization="Bearer tok", Origin="https://app.foxglove.dev"),
                          token="tok", origins=ORIGINS)
    assert b"Authorization" not in out and b"Origin: https://app.foxglove.dev" in out
    assert check_handshake(head(), token=None, origins=ORIGINS).startswith(b"GET / ")
    with pytest.raises(RefusedError, match="no valid token"):
        check_handshake(head(), token="tok", origins=ORIGINS)
    with pytest.raises(RefusedError, match="no valid token"):
        check_handshake(head("/?token=bad"), token="tok", origins=ORIGINS)
    with pytest.raises(RefusedError, match=r"origin 'https://evil.example' is not allowed"):
        check_handshake(head("/?token=tok", Origin="https://evil.example"), token="tok",
                        origins=ORIGINS)
    with pytest.raises(RefusedError, match="origin 'http://127.0.0.1:8080'"):
        check_handshake(head(Origin="http://127.0.0.1:8080"), token=None, origins=ORIGINS)
    with pytest.raises(RefusedError, match="only GET"):
        check_handshake(b"POST / HTTP/1.1\r\n\r\n", token=None, origins=ORIGINS)


def test_the_gate_frame_is_a_masked_advertise_of_the_secret_channel():
    frame = gate_frame("s3cret")
    assert frame[0] == 0x81 and frame[1] & 0x80  # FIN text, masked (a client's frame)
    n = frame[1] & 0x7F
    off = 2
    if n == 126:
        n, off = int.from_bytes(frame[2:4], "big"), 4
    mask = frame[off:off + 4]
    doc = json.loads(bytes(b ^ mask[i % 4] for i, b in enumerate(frame[off + 4:off + 4 + n])))
    assert doc["op"] == "advertise"
    (ch,) = doc["channels"]
    assert ch["id"] == GATE_CHANNEL_ID and ch["topic"] == GATE_TOPIC + "s3cret"


def test_a_network_host_needs_the_flag_and_a_token(tmp_path, monkeypatch, capsys):
    from epw_live.bridge import is_loopback, parse_args

    monkeypatch.delenv("EPW_LIVE_TOKEN", raising=False)
    assert is_loopback("127.0.0.1") and is_loopback("localhost") and not is_loopback("0.0.0.0")
    for argv in (["--host", "0.0.0.0"], ["--host", "0.0.0.0", "--allow-network"]):
        with pytest.raises(SystemExit) as e:
            parse_args(argv)
        assert e.value.code == 2
        assert "needs --allow-network and a token" in capsys.readouterr().err
    token = tmp_path / "token"
    token.write_text("short\n")
    with pytest.raises(SystemExit):
        parse_args(["--token-file", str(token)])
    assert "at least 16" in capsys.readouterr().err
    token.write_text("x" * 24 + "\n")
    args = parse_args(["--host", "0.0.0.0", "--allow-network", "--token-file", str(token)])
    assert args.token == "x" * 24
    monkeypatch.setenv("EPW_LIVE_TOKEN", "y" * 20)
    assert parse_args(["--host", "0.0.0.0", "--allow-network"]).token == "y" * 20
    assert parse_args([]).token == "y" * 20  # (a token on loopback too: the gate asks for it)
