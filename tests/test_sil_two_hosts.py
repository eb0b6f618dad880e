"""Two hosts: the plant in one network namespace, controller and trajectory in another,
joined by a veth pair; the lockstep run across the veth gives the offline run's numbers bit
for bit (each node records its bag part in-process; the parts are merged at the end).  Needs
root and ``ip netns`` (skipped otherwise, with the reason)."""

from __future__ import annotations

import json
import subprocess

import pytest
from offline_ref import flat, offline_messages

from epw_bag.opener import open_bag
from epw_msgs_py import contract as c
from epw_sil import netns
from epw_sil.launcher import SilConfig, next_domain, sil_env
from epw_sil.two_hosts import DISCOVERY, PLACEMENT, TwoHostRun, host_env
from epw_sim.scenario import load_scenario

# published once per sample by the SIL (steering_angle and cmd_vel only come from a teleop)
PER_SAMPLE = sorted(set(c.TOPICS) - {c.STEERING_ANGLE, c.CMD_VEL})
# with EPW_COMMAND_KEY set the command's effort[side] (0 right, 1 left) is the commander's
# tag of that motor (epw_msgs_py.auth), which the offline run does not compute
TAGGED = {c.DRIVE_COMMAND}
UNCHECKED_TAGS = {c.DRIVE_STATE: ("effort[2]",), c.WHEEL_REFERENCE: ("points[0].effort[0]",)}
KEY_ENV = "EPW_COMMAND_KEY"
SCENARIO = ("duration: 1.0\ngrade:\n  points: [[0.2, 0.0], [0.5, 0.1]]\n"
            "steering:\n  points_deg: [[0.3, 0.0], [0.7, 5.0]]\n")


def _stamp(msg) -> int:
    """Header stamp (ns) of a per-sample message; ``/clock`` carries it as ``clock``."""
    t = msg.clock if hasattr(msg, "clock") else msg.header.stamp
    return t.sec * 1_000_000_000 + t.nanosec


def offline_by_stamp(scn) -> dict[str, dict[int, dict[str, object]]]:
    """Topic -> header stamp -> flattened message (floats as hex) of the offline run."""
    return {topic: {_stamp(m): flat(m, bits=True) for m in msgs}
            for topic, msgs in offline_messages(scn).items()}


@pytest.fixture(scope="module")
def pair():
    """A fresh pair of namespaces for this module, removed at the end even on failure."""
    why = netns.unavailable()
    if why:
        pytest.skip(why)
    p = netns.create()
    try:
        yield p
    finally:
        netns.destroy(p)


def test_namespace_pair_is_created_and_removed():
    why = netns.unavailable()
    if why:
        pytest.skip(why)
    p = netns.create()
    try:
        assert {p.a, p.b} <= netns.existing()
        for ns, dev, addr in ((p.a, p.dev_a, p.addr_a), (p.b, p.dev_b, p.addr_b)):
            r = subprocess.run(["ip", "-n", ns, "-j", "addr", "show"], capture_output=True,
                               text=True, check=True)
            links = {i["ifname"]: i for i in json.loads(r.stdout)}
            assert set(links) == {"lo", dev}
            assert "UP" in links["lo"]["flags"] and "UP" in links[dev]["flags"]
            assert [a["local"] for a in links[dev]["addr_info"] if a["family"] == "inet"] \
                == [addr]
        assert p.exec_prefix(p.b) == ["ip", "netns", "exec", p.b]
    finally:
        netns.destroy(p)
    assert not {p.a, p.b} & netns.existing()
    netns.destroy(p)  # twice: quiet


def test_host_env_opens_discovery_to_the_other_end():
    p = netns.NetnsPair("na", "nb", "da", "db", "10.9.9.1", "10.9.9.2")
    base = {"ROS_DOMAIN_ID": "42", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
            KEY_ENV: "k"}
    a, b = host_env(base, p, "a"), host_env(base, p, "b")
    assert (a["ROS_STATIC_PEERS"], b["ROS_STATIC_PEERS"]) == ("10.9.9.2", "10.9.9.1")
    assert a["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert a[KEY_ENV] == b[KEY_ENV] == "k"  # the env passes through to both hosts
    s = host_env({**base, "ROS_STATIC_PEERS": "x"}, p, "b", "subnet")
    assert s["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET" and "ROS_STATIC_PEERS" not in s
    with pytest.raises(ValueError):
        host_env(base, p, "a", "multicast")
    with pytest.raises(ValueError):
        p.exec_prefix("elsewhere")
    assert PLACEMENT["plant"] == PLACEMENT["recorder"] != PLACEMENT["controller"]


@pytest.mark.parametrize("discovery", DISCOVERY)
def test_two_hosts_match_the_offline_run(pair, discovery, tmp_path):
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text(SCENARIO)
    scn = load_scenario(scenario)
    n = scn.n_steps + 1
    logs = tmp_path / "logs"
    cfg = SilConfig(scenario=scenario, bag=tmp_path / "bag")
    env = sil_env(logs, next_domain())
    before = netns.link_stats(pair.a, pair.dev_a)
    with TwoHostRun(cfg, pair, logs, env, discovery) as sil:
        codes = sil.wait(timeout=120)
        logs_tail = {name: sil.log(name)[-2000:] for name in codes}
        assert codes == {"plant": 0, "trajectory": 0, "controller": 0}, logs_tail
        timing = sil.timing()
    after = netns.link_stats(pair.a, pair.dev_a)
    sent, got_pk = (after[k] - before[k] for k in ("tx_packets", "rx_packets"))
    print(f"\n{discovery}: {timing['steps_per_s']:.0f} steps/s across the veth "
          f"(RTF {timing['real_time_factor']:.2f}); veth a: {sent} packets out, {got_pk} in")
    assert timing["steps"] == n
    # the samples really crossed the veth (not Fast DDS's shared memory): the controller's
    # inputs go a -> b, its commands b -> a, at least one datagram per sample each way
    assert sent >= n and got_pk >= n, (before, after)

    expected = offline_by_stamp(scn)
    stamps = [k * scn.ts_ns for k in range(n)]
    got: dict[str, dict[int, dict[str, object]]] = {}
    with open_bag(cfg.bag) as b:
        for topic, _log_time, msg in b.decoded(PER_SAMPLE):
            by_stamp = got.setdefault(topic, {})
            t = _stamp(msg)
            assert t not in by_stamp, (topic, t)  # one message per sample
            by_stamp[t] = flat(msg, bits=True)
    key = env.get(KEY_ENV)
    if key:
        from epw_msgs_py.auth import CommandAuth  # (the launcher sets the key from there)

        auth = CommandAuth(key)
    for topic in PER_SAMPLE:
        assert sorted(got.get(topic, {})) == stamps, topic
        for t in stamps:
            f, e = got[topic][t], dict(expected[topic][t])
            for tag_key in UNCHECKED_TAGS.get(topic, ()):  # (verified by their takers)
                f.pop(tag_key)
                e.pop(tag_key)
            if key and topic in TAGGED:
                # the plant's key reached the controller on the other host: its tags verify
                for side in (0, 1):
                    v_d, v_q = (float.fromhex(f[f"{k}[{side}]"]) for k in ("position",
                                                                          "velocity"))
                    e[f"effort[{side}]"] = auth.tag(side, t, v_d, v_q).hex()
            # bit for bit (the same core calls on the same floats)
            assert f == e, (topic, t)
    assert sil.merge_report.incomplete == ()  # the parts of both hosts, merged
    assert "Traceback" not in "".join(sil.log(x) for x in PLACEMENT)


def test_exec_prefix_enters_the_namespace(pair):
    """A program under exec_prefix(ns) sees that namespace's links only (no ROS)."""
    for ns, mine, other in ((pair.a, pair.dev_a, pair.dev_b), (pair.b, pair.dev_b, pair.dev_a)):
        r = subprocess.run([*pair.exec_prefix(ns), "cat", "/proc/net/dev"],
                           capture_output=True, text=True, check=True)
        assert mine in r.stdout and other not in r.stdout


def test_unavailable_says_why(monkeypatch):
    """The skip reasons, without needing root: not root, no `ip`, `ip netns add` refused."""
    monkeypatch.setattr(netns.os, "geteuid", lambda: 1000)
    assert "root" in netns.unavailable()
    monkeypatch.setattr(netns.os, "geteuid", lambda: 0)
    monkeypatch.setattr(netns.shutil, "which", lambda _name: None)
    assert "no `ip`" in netns.unavailable()
    monkeypatch.setattr(netns.shutil, "which", lambda _name: "/bin/false")
    monkeypatch.setattr(netns, "IP", "false")
    why = netns.unavailable()
    assert why.startswith("cannot create a network namespace pair: false netns add ")
