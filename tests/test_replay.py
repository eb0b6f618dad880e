"""Replay: a live subscriber receives the recorded payloads on the (remapped) topics.

Every test runs in its own ROS domain (100 + pid % 100) limited to localhost, and remaps the
topics it listens to under a per-process prefix, so parallel runs never see each other.
Results are waited for on conditions with timeouts, never with fixed sleeps.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from testdata import ROSBAG2_FIXTURES

from epw_bag.opener import open_bag
from epw_msgs_py import contract as c
from epw_replay import node as replay_cli
from epw_replay.node import Player, ReplayError, parse_remap
from epw_sil.cli import simulate

ROOT = Path(__file__).resolve().parent.parent
DOMAIN = 100 + os.getpid() % 100
PREFIX = f"/t{os.getpid()}"


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    """A 0.1 s simulated run: 101 samples on every contract topic the simulation writes."""
    d = tmp_path_factory.mktemp("replay")
    scn = d / "short.yaml"
    scn.write_text("duration: 0.1\n")
    out = d / "bag"
    assert simulate.main(["--scenario", str(scn), "--out", str(out), "--quiet"]) == 0
    return out


def recorded(bag: Path, topic: str) -> list[bytes]:
    with open_bag(bag) as b:
        return [data for _t, _lt, data in b.messages([topic])]


def wait_for(cond: Callable[[], bool], timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.005)


@pytest.fixture
def ros(monkeypatch):
    """An rclpy context in this test's domain, a node, and an executor spinning it."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(DOMAIN))
    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN)
    node = Node("replay_test", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    th = threading.Thread(target=ex.spin, daemon=True)
    th.start()
    yield node
    ex.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=ctx)
    th.join(timeout=5)


class Collector:
    """Raw subscriptions that store every payload, per topic."""

    def __init__(self, node, topics: dict[str, type], qos_of: Callable[[str], object]) -> None:
        self.got: dict[str, list[bytes]] = {t: [] for t in topics}
        self.lock = threading.Lock()
        self.subs = [
            node.create_subscription(cls, t, self._cb(t), qos_of(t), raw=True)
            for t, cls in topics.items()
        ]

    def _cb(self, topic: str) -> Callable[[bytes], None]:
        def cb(data: bytes) -> None:
            with self.lock:
                self.got[topic].append(bytes(data))
        return cb

    def count(self, topic: str) -> int:
        with self.lock:
            return len(self.got[topic])


def _cls(type_name: str) -> type:
    from epw_msgs_py.convert import message_class

    return message_class(type_name)


def test_subscriber_receives_the_recorded_payloads_with_remaps(bag, ros):
    topics = [c.WHEEL_REFERENCE, c.STEERING_ANGLE, c.RIGHT_MOTOR_VOLTAGE, c.ODOM]
    remap = {t: PREFIX + t for t in topics}
    with Player(bag, rate=4.0, topics=topics, remap=remap) as player:
        types = {p.published: _cls(p.type) for p in player.plans}
        assert {p.qos_source for p in player.plans} == {"contract"}
        col = Collector(ros, types, lambda t: c.topic(t[len(PREFIX):]).qos)
        # the original names are not published: listen there too
        stray = Collector(ros, {t: types[remap[t]] for t in topics},
                          lambda t: c.topic(t).qos)
        player.attach(ros)
        assert player.wait_for_subscribers(10.0), "no discovery within 10 s"
        stats = player.play()
    want = {remap[t]: recorded(bag, t) for t in topics}
    assert stats.published == {k: len(v) for k, v in want.items()}
    assert stats.bag_s == pytest.approx(0.1, abs=1e-9) and stats.loops == 1
    for topic, payloads in want.items():
        n = len(payloads)
        wait_for(lambda topic=topic, n=n: col.count(topic) >= n, 10.0, topic)
    for topic, payloads in want.items():
        assert col.got[topic] == payloads, topic
    assert all(not v for v in stray.got.values())
    # timing: 0.1 s of bag at rate 4 takes about 25 ms
    assert 0.02 <= stats.wall_s < 2.0


def test_clock_start_offset_and_loop(bag, ros):
    from rosgraph_msgs.msg import Clock

    remap = {c.GRADE: PREFIX + "/grade"}
    with Player(bag, rate=2.0, topics=[c.CLOCK, c.GRADE], remap=remap, clock_hz=100.0,
                start_offset=0.05, loop=True) as player:
        assert [p.recorded for p in player.plans] == [c.GRADE]  # own /clock replaces the bag's
        col = Collector(ros, {PREFIX + "/grade": _cls(player.plans[0].type)},
                        lambda t: c.topic(c.GRADE).qos)
        clocks: list[int] = []
        ros.create_subscription(Clock, c.CLOCK,
                                lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec),
                                c.topic(c.CLOCK).qos)
        player.attach(ros)
        assert player.wait_for_subscribers(10.0)
        stop = threading.Event()
        result: list = []
        th = threading.Thread(target=lambda: result.append(player.play(stop)))
        th.start()
        # 51 grade messages per loop (50..100 ms); wait for a second loop, then stop
        wait_for(lambda: col.count(PREFIX + "/grade") >= 60, 10.0, "a second loop")
        stop.set()
        th.join(timeout=10)
    stats = result[0]
    assert stats.stopped and stats.loops >= 2
    first_loop = col.got[PREFIX + "/grade"][:51]
    assert first_loop == recorded(bag, c.GRADE)[50:]
    wait_for(lambda: len(clocks) >= 6, 10.0, "/clock messages")
    assert clocks[:6] == [50_000_000 + k * 10_000_000 for k in range(6)]


@pytest.mark.rosbag2_fixtures
def test_bag_from_rosbag2_replays_with_its_offered_qos(ros):
    """The talker fixture (written by rosbag2, QoS as metadata v4 YAML) replays its
    std_msgs/String and rcl_interfaces/Log messages byte for byte."""
    talker = ROSBAG2_FIXTURES / "talker"
    topics = ["/topic", "/rosout"]
    remap = {t: PREFIX + "/talker" + t for t in topics}
    with Player(talker, rate=20.0, topics=topics, remap=remap) as player:
        assert {p.qos_source for p in player.plans} == {"bag"}
        rosout = next(p for p in player.plans if p.recorded == "/rosout")
        assert rosout.qos.durability.name == "TRANSIENT_LOCAL"
        col = Collector(ros, {p.published: _cls(p.type) for p in player.plans},
                        lambda t: next(p.qos for p in player.plans if p.published == t))
        player.attach(ros)
        assert player.wait_for_subscribers(10.0)
        stats = player.play()
    assert stats.total == 20
    for t in topics:
        want = recorded(talker, t)
        n = len(want)
        wait_for(lambda t=t, n=n: col.count(remap[t]) >= n, 10.0, t)
        assert col.got[remap[t]] == want


def test_options_are_checked(bag):
    with pytest.raises(ReplayError, match="not in"):
        Player(bag, topics=["/nope"])
    with pytest.raises(ReplayError, match="no such topic"):
        Player(bag, remap={"/nope": "/x"})
    with pytest.raises(ReplayError, match="rate"):
        Player(bag, rate=0.0)
    with pytest.raises(ReplayError, match="would share"):
        Player(bag, remap={c.ODOM: "/same", c.GRADE: "/same"})
    with pytest.raises(ReplayError, match="OLD:=NEW"):
        parse_remap(["/a=/b"])
    with pytest.raises(ReplayError, match="absolute"):
        parse_remap(["a:=/b"])
    assert parse_remap(["/a:=/b", " /c := /d "]) == {"/a": "/b", "/c": "/d"}
    with pytest.raises(ReplayError, match="cannot replay"):
        Player(bag / "missing")
    assert replay_cli.main([str(bag), "--remap", "bad"]) == 2
    assert issubclass(ReplayError, ValueError)


def test_cli_replays_into_a_live_subscriber(bag, ros):
    topic = c.WHEEL_STATES
    target = PREFIX + "/cli/wheel_states"
    col = Collector(ros, {target: _cls("sensor_msgs/msg/JointState")},
                    lambda t: c.topic(topic).qos)
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    p = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "replay.py"), str(bag), "--topics", topic,
         "--remap", f"{topic}:={target}", "--rate", "5", "--wait-subscribers", "20"],
        capture_output=True, text=True, timeout=60, env=env,
    )
    assert p.returncode == 0, p.stderr
    assert f"{topic} -> {target}" in p.stdout and "published 101 messages" in p.stdout
    # the old option still works, as --wait-for-subscribers 1 --match-timeout 20, and says so
    assert "--wait-subscribers is deprecated: use --wait-for-subscribers 1 --match-timeout 20" \
        in p.stderr
    assert f"{target}: matched " in p.stdout and "(at least 1 wanted)" in p.stdout
    want = recorded(bag, topic)
    wait_for(lambda: col.count(target) >= len(want), 10.0, target)
    assert col.got[target] == want


_NODES = ("epw_plant.node", "epw_controller.node")


def test_recorded_reference_drives_a_fresh_plant_and_controller(bag, ros, tmp_path):
    """Replaying /epw/wheel_reference of a run into a fresh plant and controller (no
    trajectory node) reproduces that run's wheel positions."""
    from sensor_msgs.msg import JointState

    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    scn = bag.parent / "short.yaml"  # the recorded run's scenario: the plant ends with it
    procs = [subprocess.Popen([sys.executable, "-m", m.rsplit(".", 1)[0], "--ros-args",
                               "-p", f"scenario:={scn}"], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, text=True)
             for m in _NODES]
    got: list[tuple[int, tuple[float, ...]]] = []
    ros.create_subscription(
        JointState, c.WHEEL_STATES,
        lambda m: got.append((m.header.stamp.sec * 10**9 + m.header.stamp.nanosec,
                              tuple(m.position))), c.topic(c.WHEEL_STATES).qos)
    try:
        # the reference already carries the steering: no trajectory node in this run
        with Player(bag, topics=[c.WHEEL_REFERENCE]) as player:
            player.attach(ros)
            assert player.wait_for_subscribers(30.0), "the nodes did not subscribe"
            player.play()
        want = {}
        with open_bag(bag) as b:
            from epw_msgs_py.codec import JointStateDecoder

            for _t, _lt, data in b.messages([c.WHEEL_STATES]):
                t, _n, pos, _v, _e = JointStateDecoder()(data)
                want[t] = pos
        last = max(want)
        wait_for(lambda: any(t >= last for t, _p in got), 30.0, "the replayed run's end")
        for t, pos in got:
            if t in want:
                assert pos == pytest.approx(want[t], abs=1e-9), t
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait(timeout=10)
