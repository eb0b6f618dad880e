"""The SIL's start-up handshake and scheduling plan, without processes."""

from __future__ import annotations

import os
from types import SimpleNamespace

import pytest

from epw_msgs_py import contract as c
from epw_nodekit.nodebase import SilNode, pin_cpus
from epw_nodekit.params import StartupError, parse_cpus
from epw_sil.launcher import SilConfig, cpu_plan, node_args


class FakeGraph:
    """What ``subscribers_ready`` reads of the ROS graph: publishers and subscriptions per
    topic as (namespace, node) pairs."""

    commanders = frozenset({c.COMMANDER})

    def __init__(self, pubs: dict[str, set[str]], subs: dict[str, set[str]]) -> None:
        self.pubs, self.subs = pubs, subs

    def _info(self, names: set[str]) -> list[SimpleNamespace]:
        return [SimpleNamespace(node_namespace="/", node_name=n) for n in sorted(names)]

    def get_publishers_info_by_topic(self, topic: str) -> list[SimpleNamespace]:
        return self._info(self.pubs.get(topic, set()))

    def get_subscriptions_info_by_topic(self, topic: str) -> list[SimpleNamespace]:
        return self._info(self.subs.get(topic, set()))

    def role_nodes(self, topic: str) -> set[tuple[str, str]]:
        return SilNode.role_nodes(self, topic)  # type: ignore[arg-type]

    def ready(self, pubs, others=0):
        return SilNode.subscribers_ready(self, pubs, others)  # type: ignore[arg-type]


def matched(n: int) -> SimpleNamespace:
    return SimpleNamespace(get_subscription_count=lambda: n)


def test_a_peer_seen_publishing_but_not_yet_subscribed_is_waited_for():
    # the controller's command writer is in the graph, its drive state reader is not:
    # DDS announces the two on separate channels, so this happens at start-up
    graph = FakeGraph(pubs={c.DRIVE_COMMAND: {"epw_controller"}},
                      subs={c.DRIVE_STATE: set()})
    pubs = [(matched(0), c.DRIVE_STATE, c.DRIVE_COMMAND, True)]
    why = graph.ready(pubs)
    assert why == f"{c.DRIVE_STATE}: /epw_controller (publishing " \
                  f"{c.DRIVE_COMMAND}) not subscribed yet"
    graph.subs[c.DRIVE_STATE] = {"epw_controller"}
    assert graph.ready(pubs) == f"{c.DRIVE_STATE}: 0 of 1 matched"  # in the graph, not matched
    pubs = [(matched(1), c.DRIVE_STATE, c.DRIVE_COMMAND, True)]
    assert graph.ready(pubs) is None
    # not strict (the latched /clock): the peer only has to be up
    graph.pubs[c.WHEEL_REFERENCE] = {"epw_trajectory"}
    assert graph.ready([(matched(0), c.CLOCK, c.WHEEL_REFERENCE, False)]) is None
    assert graph.ready([(matched(0), c.CLOCK, c.STEERING_STATE, False)]) == \
        f"no node publishes {c.STEERING_STATE} yet"


def test_recorders_are_counted_apart_from_the_sil_nodes():
    graph = FakeGraph(pubs={c.DRIVE_COMMAND: {"epw_controller"}},
                      subs={c.DRIVE_STATE: {"epw_controller"}})
    pubs = [(matched(2), c.DRIVE_STATE, c.DRIVE_COMMAND, True)]
    assert graph.ready(pubs, others=1) == f"{c.DRIVE_STATE}: 0 of 1 recorder(s) subscribed"
    graph.subs[c.DRIVE_STATE].add("epw_recorder")
    assert graph.ready(pubs, others=1) is None


def test_cpu_plan_gives_the_plant_its_own_cpu_in_lockstep_and_a_shared_one_in_real_time():
    assert cpu_plan({0}) == {}
    assert cpu_plan({3, 1}) == {"plant": "1", "controller": "3", "trajectory": "3",
                                "recorder": "3"}
    assert cpu_plan({3, 1}, realtime=True) == {"plant": "1", "controller": "1",
                                               "trajectory": "3", "recorder": "3"}
    assert cpu_plan({0, 1, 2, 3})["recorder"] == "1,2,3"
    args = node_args("controller", SilConfig(), None)
    plan = cpu_plan()
    if plan:
        assert f"cpu_affinity:={plan['controller']}" in args
    assert not any(a.startswith("cpu_affinity") for a in node_args("controller",
                                                                   SilConfig(pin=False), None))


def test_cpu_affinity_values_are_checked_against_the_cpus_at_hand():
    assert parse_cpus("", {0, 1}) == {0, 1}
    assert parse_cpus("1", {0, 1}) == {1}
    assert parse_cpus(" 0, 1 ", {0, 1}) == {0, 1}
    for bad in ("2", "a", ",", "0,5"):
        with pytest.raises(StartupError, match=r"cpu_affinity=.*among \[0, 1\]"):
            parse_cpus(bad, {0, 1})
    assert pin_cpus("") is None
    mine = os.sched_getaffinity(0)
    try:
        assert pin_cpus(str(min(mine))) == {min(mine)}
        assert os.sched_getaffinity(0) == {min(mine)}
    finally:  # every thread, as pin_cpus did (rclpy's threads of other tests too)
        for tid in os.listdir("/proc/self/task"):
            os.sched_setaffinity(int(tid), mine)


_RT_CHILD = """
import json, os, sys, threading
from epw_nodekit.nodebase import rt_priority
warned = []
log = type("L", (), {"info": lambda s, m: None, "warning": lambda s, m: warned.append(m)})()
idle = threading.Event()
t = threading.Thread(target=idle.wait)
t.start()
ok = rt_priority(7, log)
late = threading.Thread(target=lambda: print(json.dumps({"ok": ok, "warned": warned,
    "started_later": os.sched_getscheduler(0)})))
tids = [int(x) for x in os.listdir("/proc/self/task")]
pol = {tid: [os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority] for tid in tids}
print(json.dumps(pol))
late.start(); late.join(); idle.set(); t.join()
"""


def test_rt_priority_puts_every_thread_at_round_robin_or_warns_where_refused():
    """SCHED_RR, not FIFO (a spinning thread cannot hold off its peers on the CPU for good),
    on every thread of the process, a thread it did not start included."""
    import json
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _RT_CHILD], capture_output=True, text=True,
                         timeout=60, check=True).stdout.splitlines()
    policies, after = json.loads(out[0]), json.loads(out[1])
    assert len(policies) >= 2
    if after["ok"]:
        assert all(p == [os.SCHED_RR, 7] for p in policies.values()), policies
        assert after["started_later"] == os.SCHED_RR and not after["warned"]
    else:  # (no CAP_SYS_NICE): a warning that names the parameter, and nothing changed
        assert "rt_priority 7: not available here" in after["warned"][0]
        assert all(p == [os.SCHED_OTHER, 0] for p in policies.values()), policies


def test_a_reader_matched_after_the_first_sample_still_gets_it():
    """The contract's latched data topics: the lockstep's sample 0 survives a late match;
    the operator inputs are not replayed to a late node."""
    import time

    from rclpy.experimental.events_executor import EventsExecutor
    from rclpy.node import Node

    from epw_msgs_py import codec
    from epw_sil.launcher import next_domain, ros_context

    ctx = ros_context(next_domain())
    try:
        node = Node("latch_test", context=ctx)
        ex = EventsExecutor(context=ctx)
        ex.add_node(node)
        current = c.DRIVE_STATE  # the controller's one input from the plant
        got: dict[str, list[bytes]] = {current: [], c.STEERING_ANGLE: []}
        data = {current: codec.drive_state(0, (0.0, 0.0), (0.0, 0.0), (0.1, 0.2), (2.2, 2.3)),
                c.STEERING_ANGLE: codec.float64(0.1)}
        for topic in got:  # publish first, subscribe afterwards
            spec = c.topic(topic)
            node.create_publisher(spec.msg_class, topic, spec.qos).publish(data[topic])
        for topic in got:
            spec = c.topic(topic)
            node.create_subscription(spec.msg_class, topic, got[topic].append, spec.qos,
                                     raw=True)
        deadline = time.monotonic() + 10.0
        while not got[current] and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        for _ in range(10):
            ex.spin_once(timeout_sec=0.02)
        assert got[current] == [data[current]]
        assert got[c.STEERING_ANGLE] == []
        node.destroy_node()
    finally:
        ctx.try_shutdown()


def test_node_args_follow_the_recorder_kind(tmp_path):
    """Recorder ``parts``: each node gets its part folder and waits for no recorder;
    ``node``: no part folder, the SIL nodes wait for the recorder's subscriptions."""
    parts = tmp_path / "parts"
    for name in ("plant", "controller", "trajectory"):
        args = node_args(name, SilConfig(), None, parts)
        assert f"record_dir:={parts}" in args
        assert not any(a.startswith("wait_for_subscribers") for a in args)
        args = node_args(name, SilConfig(recorder="node"), None, parts)
        assert not any(a.startswith("record_dir") for a in args)
        assert "wait_for_subscribers:=1" in args
        args = node_args(name, SilConfig(record=False), None, parts)
        assert not any(a.startswith(("record_dir", "wait_for_subscribers")) for a in args)
    assert not any(a.startswith("record_dir") for a in node_args("plant", SilConfig(), None))



def test_real_time_gives_plant_and_controller_rt_priority_only():
    rt = SilConfig(realtime=True)
    for name in ("plant", "controller"):
        assert "rt_priority:=10" in " ".join(node_args(name, rt, None))
        assert "rt_priority" not in " ".join(node_args(name, SilConfig(), None))  # lockstep
        assert "rt_priority" not in " ".join(node_args(name, SilConfig(realtime=True,
                                                                        pin=False), None))
    traj = " ".join(node_args("trajectory", rt, None))
    assert "rt_priority" not in traj and "idle_priority" not in traj  # normal scheduler
    assert "idle_priority:=true" in " ".join(node_args("trajectory", SilConfig(), None))
