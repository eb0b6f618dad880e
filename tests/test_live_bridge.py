"""The live bridge speaks the Foxglove WebSocket protocol to a running SIL: every contract
topic advertised with its ros2msg schema and cdr encoding, the messages of /epw/wheel_states
(a view: the plant publishes it while the bridge subscribes) are the bag's, byte for byte
and stamp for stamp, and the bag of a run watched live is still the offline run's, bit for
bit (the bridge is off the critical path); on its own, the bridge serves a replay."""

from __future__ import annotations

import json
import re
import struct
import time

import pytest
from offline_ref import flat, offline_messages
from test_sil_e2e import TAGGED

from epw_bag.opener import open_bag
from epw_msgs_py import codec, msgdefs
from epw_msgs_py import contract as c
from epw_sil.launcher import SilConfig, SilRun, next_domain, sil_env
from epw_sim.scenario import load_scenario

ws_client = pytest.importorskip("websockets.sync.client", reason="needs websockets (test extra)")

# foxglove-sdk 0.30 negotiates the protocol's current name, foxglove.sdk.v1 (framing and ops
# as foxglove.websocket.v1); a client offering only the old name gets HTTP 400 (README)
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA = 0x01  # binary opcode of a message


def wait_for(what, pred, sil, timeout=60.0):
    deadline = time.monotonic() + timeout
    while True:
        got = pred()
        if got:
            return got
        assert time.monotonic() < deadline, f"no {what} within {timeout} s:\n" + \
            "\n".join(f"--- {n}.log\n{sil.log(n)[-1500:]}" for n in sil.procs)
        time.sleep(0.05)


def test_foxglove_protocol_serves_the_bag_messages(tmp_path):
    scenario = tmp_path / "s.yaml"
    scenario.write_text("duration: 2.0\n")
    bag, logs = tmp_path / "bag", tmp_path / "logs"
    cfg = SilConfig(scenario=scenario, bag=bag, live=True,
                    live_args=["--port", "0", "--http-port", "0"])
    got: list[tuple[int, bytes]] = []
    with SilRun(cfg, logs, sil_env(logs, next_domain()), start_plant=False) as sil:
        m = wait_for("Foxglove server", lambda: re.search(r"foxglove ws://([\d.]+):(\d+)",
                                                          sil.log("live")), sil)
        url = f"ws://{m.group(1)}:{m.group(2)}"
        with ws_client.connect(url, subprotocols=SUBPROTOCOLS, open_timeout=10,
                               max_size=None) as ws:
            assert ws.subprotocol in SUBPROTOCOLS
            info = json.loads(ws.recv(timeout=10))
            assert info["op"] == "serverInfo", info
            channels: dict[str, dict] = {}
            while len(channels) < len(c.TOPICS) + 2 + len(c.SCENE_TOPICS):
                msg = json.loads(ws.recv(timeout=10))
                if msg["op"] == "advertise":
                    channels.update({ch["topic"]: ch for ch in msg["channels"]})
            assert set(c.TOPICS) | {c.DIAGNOSTICS, c.PLANT_STATS} <= set(channels)
            for name in c.SCENE_TOPICS:  # the 3D scene, advertised live
                assert channels[name]["schemaName"] == "visualization_msgs/msg/MarkerArray"
            ch = channels[c.WHEEL_STATES]
            assert (ch["encoding"], ch["schemaName"], ch["schemaEncoding"]) == \
                ("cdr", "sensor_msgs/msg/JointState", "ros2msg")
            # the schema as the bag stores it (rosbag2's concatenated definition)
            assert ch["schema"] == msgdefs.full_definition("sensor_msgs/msg/JointState")[1]
            assert "MSG: std_msgs/Header" in ch["schema"]
            ws.send(json.dumps({"op": "subscribe",
                                "subscriptions": [{"id": 7, "channelId": ch["id"]}]}))
            wait_for("subscription", lambda: "watching 1 topics: /epw/wheel_states"
                     in sil.log("live"), sil)
            sil.start_plant()
            plant = sil.procs["plant"]
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                try:
                    frame = ws.recv(timeout=0.5)
                except TimeoutError:
                    if plant.poll() is not None:
                        break
                    continue
                if isinstance(frame, bytes) and frame[0] == MESSAGE_DATA:
                    sub_id, log_ns = struct.unpack_from("<IQ", frame, 1)
                    assert sub_id == 7
                    got.append((log_ns, frame[13:]))
        codes = sil.wait(timeout=60)
    # recorder "parts" (the default): the nodes record in-process, no recorder process
    assert codes == {"plant": 0, "trajectory": 0, "controller": 0, "live": 0}, codes
    assert sil.merge_report is not None and not sil.merge_report.incomplete, \
        sil.merge_report and sil.merge_report.summary()
    with open_bag(bag) as b:
        recorded = {codec.stamp_ns(d): d for _, _, d in b.messages([c.WHEEL_STATES])}
    assert len(recorded) == 2001
    # best effort and idle priority: the bridge may skip samples, never alter one
    assert len(got) >= 200, f"only {len(got)} of 2001 wheel states came over the WebSocket"
    for log_ns, data in got:
        stamp, pos, vel = codec.decode_wheel_states(data)
        assert log_ns == stamp  # log time = the header stamp (simulated time)
        assert data == recorded[stamp], stamp
        assert (pos, vel) == codec.decode_wheel_states(recorded[stamp])[1:]
    print(f"{len(got)} of 2001 wheel states over the WebSocket, all equal to the bag's")
    stamps = [s for s, _ in got]
    assert stamps == sorted(set(stamps)), "out of order or repeated"

    # the whole bag is still the offline run's (the tags aside: keyed per run)
    expected = offline_messages(load_scenario(scenario))
    per_sample = sorted(set(c.TOPICS) - {c.STEERING_ANGLE, c.CMD_VEL})
    with open_bag(bag) as b:
        got_all: dict[str, list] = {}
        for topic, _, msg in b.decoded(per_sample):
            got_all.setdefault(topic, []).append(flat(msg))
    for topic in per_sample:
        exp = [flat(m) for m in expected[topic]]
        assert len(got_all[topic]) == len(exp) == 2001, topic
        for f, e in zip(got_all[topic], exp):
            for key in TAGGED.get(topic, ()):  # (the tags: keyed per run)
                f.pop(key), e.pop(key)
            assert f == e, topic


def test_foxglove_serves_a_replay(tmp_path):
    """The bridge on its own (``epw-live``) attaches to ``scripts/replay.py`` on its domain."""
    import os
    import subprocess
    import sys

    from testdata import write_sample_bag

    from epw_sil.launcher import ROOT

    bag = tmp_path / "bag"
    write_sample_bag(bag, steps=500)
    env = dict(os.environ, ROS_DOMAIN_ID=str(next_domain()),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    log = tmp_path / "live.log"
    topics = (c.WHEEL_STATES, c.ODOM)
    with open(log, "w") as out:
        live = subprocess.Popen([sys.executable, str(ROOT / "scripts" / "live.py"), "--port",
                                 "0", "--no-dashboard"], env=env, stdout=out,
                                stderr=subprocess.STDOUT, cwd=ROOT)
    got: dict[str, list[bytes]] = {t: [] for t in topics}
    try:
        deadline = time.monotonic() + 30
        while not (m := re.search(r"foxglove (ws://\S+)", log.read_text())):
            assert live.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.05)
        with ws_client.connect(m.group(1), subprotocols=SUBPROTOCOLS, max_size=None) as ws:
            ids: dict[int, str] = {}
            while len(ids) < len(topics):
                msg = json.loads(ws.recv(timeout=10))
                if msg["op"] == "advertise":
                    subs = [{"id": k, "channelId": ch["id"]} for k, ch in
                            enumerate(msg["channels"]) if ch["topic"] in topics]
                    ids = {s["id"]: next(ch["topic"] for ch in msg["channels"]
                                         if ch["id"] == s["channelId"]) for s in subs}
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            while "watching 2 topics" not in log.read_text():
                assert time.monotonic() < deadline, log.read_text()
                time.sleep(0.05)
            # the replay waits until the bridge's subscriptions are matched
            rep = subprocess.Popen([sys.executable, str(ROOT / "scripts" / "replay.py"),
                                    str(bag), "--topics", *topics, "--wait-subscribers", "20"],
                                   env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                   text=True, cwd=ROOT)
            end = time.monotonic() + 40
            while time.monotonic() < end and sum(map(len, got.values())) < 1000:
                try:
                    frame = ws.recv(timeout=0.5)
                except TimeoutError:
                    if rep.poll() is not None:
                        end = min(end, time.monotonic() + 2)  # (a last drain)
                    continue
                if isinstance(frame, bytes) and frame[0] == MESSAGE_DATA:
                    sub_id = struct.unpack_from("<I", frame, 1)[0]
                    got[ids[sub_id]].append(frame[13:])
            out_text = rep.communicate(timeout=30)[0]
            assert rep.returncode == 0, out_text
    finally:
        live.terminate()
        live.wait(timeout=20)
    assert live.returncode == 0, log.read_text()
    with open_bag(bag) as b:
        recorded = {t: [bytes(d) for _, _, d in b.messages([t])] for t in topics}
    for t in topics:
        # best effort: a message may be skipped, none altered, reordered or repeated
        it = iter(recorded[t])
        assert all(any(d == r for r in it) for d in got[t]), t
        assert len(got[t]) >= 0.9 * len(recorded[t]), (t, len(got[t]))
