"""The live bridge's pure parts: topic registry, decimation, real-time factor, the dashboard's
frame (against values computed here by hand), and the web side's input checks."""

from __future__ import annotations

import json

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from epw_core.errors import EpwError
from epw_live import layout
from epw_live.decimate import Backlog, Latest, RtfMeter
from epw_live.frame import FrameBuilder
from epw_live.registry import LiveError, registry
from epw_live.web import LAYOUT, Hub, parse_steer, same_origin
from epw_msgs_py import codec, convert, msgdefs
from epw_msgs_py import contract as c

MS = 1_000_000


def test_registry_gives_the_bags_schema_text_and_refuses_duplicates():
    reg = registry([(c.WHEEL_STATES, "sensor_msgs/msg/JointState"),
                    (c.ODOM, "nav_msgs/msg/Odometry")])
    t = reg[c.ODOM]
    assert (t.schema_encoding, t.schema_name) == ("ros2msg", "nav_msgs/msg/Odometry")
    assert t.schema_text == msgdefs.full_definition("nav_msgs/msg/Odometry")[1]
    # dependencies included, as rosbag2 concatenates them
    assert "MSG: geometry_msgs/PoseWithCovariance" in t.schema_text
    with pytest.raises(LiveError, match="twice"):
        registry([(c.ODOM, "nav_msgs/msg/Odometry")] * 2)
    assert issubclass(LiveError, EpwError)


def test_latest_keeps_the_newest_and_reports_only_what_changed():
    lat = Latest()
    for k in range(1000):  # 1 s of samples between two ticks
        lat.put("/a", bytes([k % 256]))
    lat.put("/b", b"x")
    assert lat.take() == {"/a": bytes([999 % 256]), "/b": b"x"}
    assert lat.take() == {}
    lat.put("/b", b"y")
    assert lat.take() == {"/b": b"y"} and lat.counts == {"/a": 1000, "/b": 2}


def test_backlog_drains_in_order_and_drops_the_oldest():
    b = Backlog(maxlen=3)
    for k in range(5):
        b.put(bytes([k]))
    assert b.drain() == [b"\x02", b"\x03", b"\x04"] and b.drain() == []
    with pytest.raises(EpwError):
        Backlog(maxlen=0)


def test_rtf_meter_over_its_window():
    m = RtfMeter(window_s=1.0)
    assert m.feed(0.0, 0.0) is None
    for k in range(1, 31):  # wall 0.1 s per tick, sim 0.05 s: RTF 0.5
        m.feed(0.1 * k, 0.05 * k)
    assert m.value == pytest.approx(0.5)
    for k in range(31, 61):  # then twice real time: the old half leaves the window
        m.feed(0.1 * k, 1.5 + 0.2 * (k - 30))
    assert m.value == pytest.approx(2.0)
    m.feed(6.1, 0.0)  # a replay looped: simulated time went back
    assert m.value is None
    with pytest.raises(EpwError):
        RtfMeter(window_s=0.0)


def _diag(name: str, level: int, **values: str) -> bytes:
    st = DiagnosticStatus(level=bytes([level]), name=name, message="msg",
                          values=[KeyValue(key=k, value=v) for k, v in values.items()])
    return codec.serialize(DiagnosticArray(status=[st]))


def test_frame_pairs_the_reference_by_stamp_and_measures_the_radius():
    R = 0.17  # m: the frame must find it from the odometry, not be told
    t = 10 * MS

    def ws(stamp: int, pos: tuple[float, float], vel: tuple[float, float]) -> bytes:
        return codec.serialize(convert.wheel_states(stamp, pos, vel, (0.0, 0.0)))

    def ref(stamp: int, p: tuple[float, float], w: tuple[float, float]) -> bytes:
        return codec.serialize(convert.wheel_reference(stamp, MS, p, w, (0.0, 0.0), p, w,
                                                       (0.0, 0.0)))
    # the newest wheel states (12 ms) lost its reference (best effort); 10 ms has one
    states = [ws(9 * MS, (0.9, 0.8), (2.0, 1.8)), ws(t, (1.0, 0.9), (2.0, 1.8)),
              ws(12 * MS, (1.2, 1.1), (2.2, 2.0))]
    odom = codec.serialize(convert.odometry(12 * MS, 1.5, 0.25, 0.1, R * (2.2 + 2.0) / 2, 0.0))
    # the reference node runs ahead: up to 25 samples later than the wheel states, newest last
    refs = [ref(k * MS, (0.0, 0.0), (1.0, 1.0)) for k in range(0, 36) if k not in (10, 12)]
    refs.insert(10, ref(t, (1.001, 0.9005), (2.1, 1.7)))
    refs[-1] = ref(35 * MS, (0.0, 0.0), (2.5, 1.5))
    volt_r = codec.serialize(convert.vector3_stamped(t, 1.5, 20.0, 0.0))
    cur_l = codec.serialize(convert.vector3_stamped(t, -0.5, 3.25, 0.0))
    fb = FrameBuilder()
    f = fb.update({c.ODOM: odom, c.CLOCK: codec.clock(12 * MS), c.WHEEL_STATES: states[-1],
                   c.RIGHT_MOTOR_VOLTAGE: volt_r, c.LEFT_MOTOR_CURRENT: cur_l},
                  refs, [_diag("epw_plant", 2, drive_state="held", brake="engaged"),
                         _diag("epw_controller", 0)], states)
    assert f["radius_m"] == pytest.approx(R, rel=1e-12)
    assert (f["t"], f["ws_t"], f["pos"], f["vel"]) == (0.012, 0.01, [1.0, 0.9], [2.0, 1.8])
    assert f["ref_pos"] == [1.001, 0.9005] and f["ref_vel"] == [2.1, 1.7]
    assert f["ref_ahead"] == [2.5, 1.5]
    assert f["err_mm"] == pytest.approx([1e3 * R * 0.001, 1e3 * R * 0.0005])
    assert f["vd"] == [1.5, None] and f["vq"] == [20.0, None]
    assert f["iq"] == [None, 3.25] and f["id"] == [None, -0.5]
    assert f["pose"] == pytest.approx([1.5, 0.25, 0.1])
    assert f["drive"] == {"state": "held", "brake": "engaged", "level": "ERROR",
                          "message": "msg"}
    assert f["nodes"] == {"epw_plant": "ERROR", "epw_controller": "OK"}
    json.dumps(f, allow_nan=False)  # what the bridge sends
    # a bad payload is counted, the rest of the frame stands
    g = fb.update({c.GRADE: b"\x00\x01\x00\x00junk"}, refs, [b"nonsense"], states)
    assert g["errors"] == {c.GRADE: 1, c.DIAGNOSTICS: 1} and g["pos"] == [1.0, 0.9]
    # no recent reference of any recent stamp: the newest state, no stale reference or error
    h = fb.update({c.WHEEL_STATES: states[-1]}, refs[-3:], [], states)
    assert h["pos"] == [1.2, 1.1] and h["ref_pos"] is None and h["err_mm"] is None


def test_a_given_radius_is_kept():
    fb = FrameBuilder(wheel_radius=0.2)
    ws = codec.serialize(convert.wheel_states(0, (0.0, 0.0), (2.0, 2.0), (0.0, 0.0)))
    odom = codec.serialize(convert.odometry(0, 0.0, 0.0, 0.0, 0.34, 0.0))
    assert fb.update({c.ODOM: odom, c.WHEEL_STATES: ws}, [], [])["radius_m"] == 0.2


def test_steer_bodies_are_checked():
    assert parse_steer(b'{"delta": 0.25}') == 0.25
    assert parse_steer(b'{"delta": -1}') == -1.0
    for bad in (b'{"delta": 1.5}', b'{"delta": NaN}', b'{"delta": true}', b'{"d": 0}',
                b"[]", b"\xff", b'{"delta": "0.1"}'):
        with pytest.raises(LiveError, match="steer"):
            parse_steer(bad)


def test_same_origin():
    assert same_origin(None, "127.0.0.1:8080")
    assert same_origin("http://127.0.0.1:8080", "127.0.0.1:8080")
    assert not same_origin("https://evil.example", "127.0.0.1:8080")
    assert not same_origin("http://127.0.0.1:9999", "127.0.0.1:8080")


def test_hub_drops_frames_for_a_slow_client_without_blocking():
    hub = Hub(depth=2)
    hub.publish("0")
    q = hub.join()  # gets the newest frame first
    for k in range(1, 5):
        hub.publish(str(k))
    assert [q.get_nowait(), q.get_nowait()] == ["0", "1"] and hub.dropped == 3
    hub.leave(q)
    assert hub.clients == []


def test_shipped_foxglove_layout_is_the_generated_one_and_names_only_served_topics():
    shipped = json.loads(LAYOUT.read_text())
    assert shipped == json.loads(layout.layout_json())
    served = {*c.TOPICS, c.PLANT_STATS, c.DIAGNOSTICS, *c.SCENE_TOPICS}
    topics = layout.topics_used(shipped)
    assert topics and topics <= served, topics - served
    assert {c.WHEEL_STATES, c.WHEEL_REFERENCE, c.ODOM, c.RIGHT_MOTOR_VOLTAGE,
            c.RIGHT_MOTOR_CURRENT, c.CMD_VEL, *c.SCENE_TOPICS} <= topics
    # the 3D panel beside the plots, with the scene's topics in frame odom; the operator's
    panels = {}

    def walk(x):
        if isinstance(x, dict):
            if x.get("type") == "panel":
                panels.setdefault(x["panelType"], []).append(x["config"])
            for v in x.values():
                walk(v)
        elif isinstance(x, list):
            for v in x:
                walk(v)
    walk(shipped)
    (three_d,) = panels["ThreeDee"]
    assert set(three_d["topics"]) == set(c.SCENE_TOPICS)
    assert three_d["followTf"] == three_d["fixedFrame"] == c.ODOM_FRAME
    (teleop,) = panels["Teleop"]
    assert teleop["topic"] == c.CMD_VEL and teleop["publishRate"] >= 5
    (stop,) = panels["ServiceCall"]
    assert stop["serviceName"] == c.SAFE_STOP
    assert len(panels["Plot"]) >= 7


def test_the_launcher_starts_the_bridge_off_the_critical_path():
    from epw_sil.launcher import SilConfig, cpu_plan, live_args

    lock = live_args(SilConfig(live=True, live_args=["--port", "0"]))
    assert lock[0] == "--idle-priority" and lock[-2:] == ["--port", "0"]
    if "recorder" in cpu_plan():  # beside the recorder, away from plant and controller
        assert lock[lock.index("--cpu-affinity") + 1] == cpu_plan()["recorder"]
    assert "--idle-priority" not in live_args(SilConfig(live=True, realtime=True, pin=False))
    assert live_args(SilConfig(live=True, pin=False)) == ["--idle-priority"]


def test_frames_never_carry_nan_into_json():
    from epw_live.bridge import finite

    doc = finite({"a": float("nan"), "b": [1.0, float("inf")], "c": {"d": -float("inf")},
                  "e": "x", "f": 2})
    assert doc == {"a": None, "b": [1.0, None], "c": {"d": None}, "e": "x", "f": 2}
    json.dumps(doc, allow_nan=False)
