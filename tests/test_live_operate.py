"""Operating the chair from Foxglove, the protocol spoken directly: a client advertises a
geometry_msgs/Twist channel on /epw/cmd_vel (what Foxglove's Teleop panel does) and publishes,
the chair turns (free-drive mode); it calls the /epw/plant/safe_stop service, the drive stops;
a client from another origin, or without the token when one is set, is refused."""

from __future__ import annotations

import json
import re
import struct
import time

import pytest

from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_plant.node import EXIT_FAULT
from epw_sil.launcher import SilConfig, SilRun, next_domain, sil_env

ws_client = pytest.importorskip("websockets.sync.client", reason="needs websockets (test extra)")
from websockets.exceptions import InvalidStatus  # noqa: E402

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA, SERVICE_RESPONSE = 0x01, 0x03  # server -> client binary opcodes
CLIENT_MESSAGE, SERVICE_REQUEST = 0x01, 0x02  # client -> server
TOKEN = "a-test-token-of-32-characters-xx"


def twist(v: float, w: float) -> bytes:
    """CDR geometry_msgs/Twist, as Foxglove writes it (little endian)."""
    return b"\x00\x01\x00\x00" + struct.pack("<6d", v, 0.0, 0.0, 0.0, 0.0, w)


def until(pred, timeout: float, what: str, sil: SilRun):
    deadline = time.monotonic() + timeout
    while not (got := pred()):
        assert time.monotonic() < deadline, f"{what} within {timeout} s:\n" + \
            "\n".join(f"--- {n}.log\n{sil.log(n)[-2000:]}" for n in sil.procs)
        time.sleep(0.02)
    return got


def hello(ws) -> tuple[dict, dict[str, dict], dict[str, dict]]:
    """serverInfo, then the advertised channels and services (by topic / name)."""
    info = json.loads(ws.recv(timeout=10))
    assert info["op"] == "serverInfo", info
    channels: dict[str, dict] = {}
    services: dict[str, dict] = {}
    while c.WHEEL_STATES not in channels or c.SAFE_STOP not in services:
        msg = json.loads(ws.recv(timeout=10))
        if msg["op"] == "advertise":
            channels.update({ch["topic"]: ch for ch in msg["channels"]})
        elif msg["op"] == "advertiseServices":
            services.update({s["name"]: s for s in msg["services"]})
    return info, channels, services


def test_teleop_twist_turns_the_chair_and_the_safe_stop_service_stops_it(tmp_path):
    scenario = tmp_path / "free.yaml"
    scenario.write_text("duration: 8.0\ngrade:\n  points: [[0.0, 0.0]]\n")
    logs = tmp_path / "logs"
    cfg = SilConfig(scenario=scenario, bag=tmp_path / "bag", realtime=True, live=True,
                    params={"trajectory": {"mode": "cmd_vel"}},
                    live_args=["--port", "0", "--no-dashboard"])
    speeds: list[tuple[int, float, float]] = []  # (stamp, ω_r, ω_l) over the WebSocket
    with SilRun(cfg, logs, sil_env(logs, next_domain()), start_plant=False) as sil:
        m = until(lambda: re.search(r"foxglove ws://([\d.]+):(\d+)", sil.log("live")), 60,
                  "no Foxglove server", sil)
        with ws_client.connect(f"ws://{m.group(1)}:{m.group(2)}", subprotocols=SUBPROTOCOLS,
                               open_timeout=10, max_size=None) as ws:
            info, channels, services = hello(ws)
            assert {"clientPublish", "services"} <= set(info["capabilities"]), info
            assert "cdr" in info["supportedEncodings"]
            stop = services[c.SAFE_STOP]
            assert stop["type"] == "std_srvs/srv/Trigger"
            ws.send(json.dumps({"op": "advertise", "channels": [{
                "id": 1, "topic": c.CMD_VEL, "encoding": "cdr",
                "schemaName": "geometry_msgs/msg/Twist", "schemaEncoding": "ros2msg",
                "schema": "Vector3 linear\nVector3 angular\n"}]}))
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": 5, "channelId": channels[c.WHEEL_STATES]["id"]}]}))
            until(lambda: "publishes /epw/cmd_vel" in sil.log("live"), 20,
                  "the bridge did not take the Twist channel", sil)
            frame = bytes([CLIENT_MESSAGE]) + struct.pack("<I", 1) + twist(1.0, 0.5)
            for _ in range(5):
                ws.send(frame)
            sil.start_plant()
            plant = sil.procs["plant"]
            stopped_at: int | None = None
            answer: bytes | str | None = None
            next_cmd = 0.0
            while plant.poll() is None:
                if time.monotonic() >= next_cmd:  # 20 Hz, as a Teleop panel would
                    ws.send(frame)
                    next_cmd = time.monotonic() + 0.05
                try:
                    got = ws.recv(timeout=0.02)
                except TimeoutError:
                    continue
                if isinstance(got, bytes) and got[0] == MESSAGE_DATA:
                    stamp, _pos, vel = codec.decode_wheel_states(got[13:])
                    speeds.append((stamp, *vel))
                    if stopped_at is None and stamp >= 4_000_000_000:
                        stopped_at = stamp  # turning at 1 m/s: now stop it
                        req = b"\x00\x01\x00\x00\x00"  # (an empty message in CDR)
                        ws.send(bytes([SERVICE_REQUEST]) + struct.pack("<III", stop["id"], 9, 3)
                                + b"cdr" + req)
                elif isinstance(got, bytes) and got[0] == SERVICE_RESPONSE:
                    answer = got
                elif isinstance(got, str) and "serviceCallFailure" in got:
                    answer = got
        codes = sil.wait(timeout=60)
        live_log = sil.log("live")
        plant_log = sil.log("plant")
    # the run ends held in the safe state (nobody released the brake): the plant says so
    assert codes["plant"] == EXIT_FAULT and "ended in the safe state" in plant_log, \
        (codes, plant_log[-3000:])
    assert isinstance(answer, bytes), f"the safe stop was not answered: {answer!r}"
    sid, call, n = struct.unpack_from("<III", answer, 1)
    assert (sid, call, answer[13:13 + n]) == (stop["id"], 9, b"cdr")
    from rclpy.serialization import deserialize_message
    from std_srvs.srv import Trigger

    resp = deserialize_message(answer[13 + n:], Trigger.Response)
    assert resp.success, resp.message
    assert "operator stop (service)" in plant_log, plant_log[-3000:]
    assert "safe stop requested from Foxglove client" in live_log
    # the chair turned left at about 1 m/s and 0.5 rad/s before the stop (R, L: Table 1)
    from epw_plant.params import EPWParams

    p = EPWParams()
    assert stopped_at is not None, f"{len(speeds)} wheel states, the last {speeds[-1:]}"
    turning = [(wr, wl) for s, wr, wl in speeds if 2.5e9 <= s <= stopped_at]
    assert len(turning) > 50, len(turning)
    for wr, wl in turning:
        v, w = 0.5 * (wr + wl) * p.R, (wr - wl) * p.R / p.L
        assert abs(v - 1.0) < 0.1 and abs(w - 0.5) < 0.1, (v, w)
    # and stopped for good, the Twist still coming: the last second at rest
    end = [(wr, wl) for s, wr, wl in speeds if s >= 7_000_000_000]
    assert end and all(abs(wr) < 0.05 and abs(wl) < 0.05 for wr, wl in end), end[-5:]


@pytest.fixture
def gated_bridge(tmp_path):
    """``epw-live`` alone with a token, on loopback (no SIL: the gate is what is tested)."""
    import os
    import subprocess
    import sys

    from epw_sil.launcher import ROOT

    (tmp_path / "token").write_text(TOKEN + "\n")
    env = dict(os.environ, ROS_DOMAIN_ID=str(next_domain()),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    env.pop("EPW_LIVE_TOKEN", None)
    log = tmp_path / "live.log"
    with open(log, "w") as out:
        proc = subprocess.Popen([sys.executable, str(ROOT / "scripts" / "live.py"), "--port",
                                 "0", "--no-dashboard", "--token-file",
                                 str(tmp_path / "token")], env=env, stdout=out,
                                stderr=subprocess.STDOUT, cwd=ROOT)
    try:
        deadline = time.monotonic() + 30
        while not (m := re.search(r"foxglove (ws://\S+)", log.read_text())):
            assert proc.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.05)
        yield m.group(1).rstrip("/") + "/", log
    finally:
        proc.terminate()
        proc.wait(timeout=20)
    assert proc.returncode == 0, log.read_text()


def test_the_gate_refuses_other_origins_and_clients_without_the_token(gated_bridge):
    url, log = gated_bridge
    assert "clients must give the token" in log.read_text()
    for target, headers in ((url, {}),  # no token
                            (url + "?token=wrong-token-of-32-characters-xxx", {}),
                            (url + f"?token={TOKEN}", {"Origin": "https://evil.example"})):
        with pytest.raises(InvalidStatus) as err:
            ws_client.connect(target, subprotocols=SUBPROTOCOLS, open_timeout=10,
                              additional_headers=headers)
        assert err.value.response.status_code == 403, target
    for target, headers in ((url + f"?token={TOKEN}", {}),
                            (url, {"Authorization": f"Bearer {TOKEN}",
                                   "Origin": "https://app.foxglove.dev"})):
        with ws_client.connect(target, subprotocols=SUBPROTOCOLS, open_timeout=10,
                               additional_headers=headers, max_size=None) as ws:
            info, _channels, services = hello(ws)
            assert c.SAFE_STOP in services and "clientPublish" in info["capabilities"]
