"""Teleop steering on /epw/steering_angle from a separate node: the sign reaches the wheels;
with the run's key only signed steering steers (forged and replayed inputs are refused,
counted and still in the reference node's input log).

The test node paces the lockstep plant as a recorder does (``pacing.PlantPacer``), so the plant
is never more than :data:`PACE` samples ahead of it: the turn to the right lands at the same
simulated time however slowly the test node runs."""

from __future__ import annotations

import re
import time

import rclpy
from pacing import PACE, PLANT_PARAMS, PlantPacer
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node

from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_msgs_py.auth import KEY_ENV, AuthError, CommandAuth, SenderClock
from epw_sil.launcher import SilConfig, SilRun, next_domain, ros_context, sil_env

T_RIGHT = 1_200_000_000  # ns of simulated time: the turn to the right


def test_teleop_steering_turns_the_chair_the_right_way(tmp_path):
    scenario = tmp_path / "straight.yaml"
    scenario.write_text("duration: 6.0\nsteering:\n  points_deg: [[0.0, 0.0]]\n")
    domain = next_domain()
    logs = tmp_path / "logs"
    logs.mkdir()
    ctx = ros_context(domain)
    node = Node("steering_test", context=ctx)
    ex = EventsExecutor(context=ctx)
    ex.add_node(node)
    seen: dict[str, dict[int, tuple]] = {"ref": {}, "ws": {}, "state": {}}

    def keep(key, decode):
        return lambda data: seen[key].__setitem__(decode(data)[0], decode(data))

    for topic, key, dec in (
        (c.WHEEL_REFERENCE, "ref", lambda d: codec.decode_wheel_reference(d, 1_000_000)),
        (c.WHEEL_STATES, "ws", codec.decode_wheel_states),
        (c.STEERING_STATE, "state", codec.decode_vector3_stamped),
    ):
        spec = c.TOPICS[topic]
        node.create_subscription(spec.msg_class, topic, keep(key, dec), spec.qos, raw=True)
    steer = node.create_publisher(c.TOPICS[c.STEERING_ANGLE].msg_class, c.STEERING_ANGLE,
                                  c.TOPICS[c.STEERING_ANGLE].qos)
    cfg = SilConfig(scenario=scenario, bag=tmp_path / "bag", params={
        "plant": PLANT_PARAMS})
    env = sil_env(logs, domain)
    auth, forger = CommandAuth(env[KEY_ENV]), CommandAuth("ab" * 16)
    pacer = PlantPacer(node, {c.WHEEL_STATES, c.STEERING_STATE}, auth)
    stamp = SenderClock()
    sent_forged = sent_replayed = 0
    first = codec.steering(stamp(), 0.3, auth)  # (replayed during the right turn)
    try:
        with SilRun(cfg, logs, env, start_plant=False) as sil:
            # forgeries first: untagged and under another key, a hard left that must not
            # take over; then the teleop link (the lockstep run is fast), then the run
            deadline = time.monotonic() + 60
            while "forged" not in sil.log("trajectory"):
                assert time.monotonic() < deadline, sil.log("trajectory")
                for who in (None, forger):
                    steer.publish(codec.steering(stamp(), 0.5, who))
                    sent_forged += 1
                ex.spin_once(timeout_sec=0.02)
            assert "teleop steering takes over" not in sil.log("trajectory")
            steer.publish(first)
            while "teleop steering takes over" not in sil.log("trajectory"):
                assert time.monotonic() < deadline, sil.log("trajectory")
                steer.publish(codec.steering(stamp(), 0.3, auth))
                ex.spin_once(timeout_sec=0.02)
            sil.start_plant()
            plant = sil.procs["plant"]
            while plant.poll() is None and time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.002)
                newest = max(seen["ws"], default=-1)
                pacer.ack(newest)
                if newest >= T_RIGHT:
                    steer.publish(codec.steering(stamp(), -0.3, auth))  # now turn right
                    steer.publish(first)  # the left turn's input again: a replay
                    steer.publish(codec.steering(stamp(), 0.5, forger))
                    sent_replayed += 1
                    sent_forged += 1
            codes = sil.wait(timeout=30)
            assert codes["plant"] == 0, sil.log("plant")
            t_end = time.monotonic() + 2.0
            while time.monotonic() < t_end and len(seen["ws"]) < 6001:
                ex.spin_once(timeout_sec=0.01)
            log = sil.log("trajectory")
    finally:
        node.destroy_node()
        ctx.try_shutdown()
    assert "teleop steering takes over: 0.3 rad" in log
    assert "teleop steering takes over: 0.5" not in log
    assert re.search(r"steering_angle: message refused: effort\[0\] \(tag\)", log), log
    assert re.search(r"steering_angle: message refused: stamp \d+ ns is not newer", log), log
    assert sent_replayed > 0
    # the final /diagnostics of the reference node count them; the bag holds every input
    # the reference node received, the refused ones too
    from epw_bag.opener import open_bag
    from epw_sil.faults.probe import _final_diagnostics

    traj = _final_diagnostics(tmp_path / "bag")["epw_trajectory"]
    forged, replayed = int(traj["refused_steer_forged"]), int(traj["refused_steer_replayed"])
    assert forged >= 2 and replayed >= 1, traj
    with open_bag(tmp_path / "bag") as b:
        logged = [data for t, _lt, data in b.messages() if t == c.STEERING_ANGLE]

    def verifies(data: bytes) -> bool:
        try:
            codec.decode_steering(data, auth)
        except AuthError:
            return False
        return True
    assert sum(not verifies(d) for d in logged) >= forged  # (the final status may lag)
    assert logged.count(first) >= 1 + replayed
    assert sum(map(verifies, logged)) > sent_replayed  # the genuine ones, all in the bag
    left_turn = right_turn = 0
    for stamp, (_, _, delta, _) in seen["state"].items():
        if stamp not in seen["ref"] or stamp not in seen["ws"] or stamp < 500_000_000:
            continue
        (_, _, (_, (vr, vl), _), _), (_, _, (wr, wl)) = seen["ref"][stamp], seen["ws"][stamp]
        if delta > 0.05:  # shaped δ > 0 (left turn): right wheel outer, faster
            left_turn += 1
            assert vr > vl and wr > wl, (stamp, delta, vr, vl, wr, wl)
        elif delta < -0.05:
            right_turn += 1
            assert vr < vl and wr < wl, (stamp, delta, vr, vl, wr, wl)
    assert left_turn > 200 and right_turn > 200, (left_turn, right_turn)
    # paced: the turn to the right began within the window of its simulated time
    deltas = sorted((t, v[2]) for t, v in seen["state"].items())
    peak = max(d for _, d in deltas)
    t_turn = min(t for t, d in deltas if t > T_RIGHT and d < peak - 1e-3)
    # (the plant at most PACE samples past the last sample acknowledged before the switch,
    # the reference node 25 ahead of it; the rest is one message's delivery)
    assert T_RIGHT < t_turn < T_RIGHT + 3 * PACE * 1_000_000, (t_turn, peak)
    assert rclpy.ok(context=ctx) is False
