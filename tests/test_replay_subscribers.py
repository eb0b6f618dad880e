"""Replay into subscribers that were there first: every message of every topic arrives.

The outside subscriber (reliable, volatile, a queue deeper than the bag) lives in this process
and spins before ``scripts/replay.py --rate 5`` starts on a fresh domain.  Without the start-up
gate (``--match-timeout 0``) such a run lost 7 of 8 of the messages here (the replay's
participant discovered the subscriber after the bag was over); with it, none.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from testdata import write_sample_bag

from epw_bag.opener import open_bag
from epw_msgs_py.convert import message_class
from epw_replay import node as replay_cli
from epw_sil.launcher import next_domain

ROOT = Path(__file__).resolve().parent.parent
STEPS, DT_NS = 400, 5_000_000  # 2 s of sim time on all 16 contract topics: 6400 messages
DELAY_S = 0.3


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("replay_subscribers") / "bag"
    write_sample_bag(out, steps=STEPS, dt_ns=DT_NS)
    return out


def recorded(bag: Path) -> tuple[dict[str, str], dict[str, list[bytes]]]:
    """Types and payloads (in log order) of every topic of the bag."""
    with open_bag(bag) as b:
        types = {t: info.type for t, info in b.topics.items()}
        payloads: dict[str, list[bytes]] = {t: [] for t in types}
        for topic, _lt, data in b.messages(list(types)):
            payloads[topic].append(bytes(data))
    return types, payloads


def test_a_subscriber_started_first_receives_every_message_in_order(bag, monkeypatch):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    types, want = recorded(bag)
    assert len(types) == 16 and all(len(v) == STEPS for v in want.values())
    domain = next_domain()
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("outside_subscriber", context=ctx)
    got: dict[str, list[bytes]] = {t: [] for t in types}
    lock = threading.Lock()

    def keep(topic: str):
        def cb(data: bytes) -> None:
            with lock:
                got[topic].append(bytes(data))
        return cb

    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=12_000,
                     reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
    for topic, type_name in types.items():
        node.create_subscription(message_class(type_name), topic, keep(topic), qos, raw=True)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    spinner = threading.Thread(target=ex.spin, daemon=True)
    spinner.start()
    try:
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
        p = subprocess.run(
            # --wait-for-subscribers 1: start on the event "every publisher matched", not on
            # the default's 3 s graph watch, which a loaded machine can overrun
            [sys.executable, str(ROOT / "scripts" / "replay.py"), str(bag), "--rate", "5",
             "--delay", str(DELAY_S), "--wait-for-subscribers", "1"],
            capture_output=True, text=True, timeout=90, env=env)
        assert p.returncode == 0, p.stderr
        total = sum(map(len, want.values()))
        deadline = time.monotonic() + 15.0
        while True:
            with lock:
                n = sum(map(len, got.values()))
            if n >= total or time.monotonic() > deadline:
                break
            time.sleep(0.01)
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        spinner.join(timeout=5)
    with lock:
        counts = {t: f"{len(got[t])}/{len(want[t])}" for t in types}
        assert all(got[t] == want[t] for t in types), counts  # 100 %, in recorded order
    # the report: every topic matched what the graph showed, then the delay, then play
    for topic in types:
        m = re.search(rf"^{re.escape(topic)}: matched (\d+) of (\d+) subscription\(s\) seen "
                      r"in the graph \(at least 1 wanted\) after [0-9.]+ s$", p.stdout, re.M)
        assert m and m.group(1) == m.group(2) != "0", (topic, p.stdout)
    assert re.search(r"^publishers ready after [0-9.]+ s$", p.stdout, re.M), p.stdout
    wall = float(re.search(r"published 6400 messages \(\+0 /clock\) in ([0-9.]+) s",
                           p.stdout).group(1))
    assert wall >= DELAY_S + 2.0 / 5 * 0.9, p.stdout
    assert "warning" not in p.stderr and "error" not in p.stderr, p.stderr


@pytest.mark.parametrize(("args", "text"), [
    (["--wait-for-subscribers", "-1"], "--wait-for-subscribers=-1: must be an integer >= 0"),
    (["--delay", "-0.5"], "--delay=-0.5: must be a finite number >= 0 s"),
    (["-d", "nan"], "--delay=nan: must be a finite number"),
    (["--match-timeout", "-1"], "--match-timeout=-1.0: must be a finite number >= 0 s"),
    (["--discovery", "-2"], "--discovery=-2.0"),
    (["--wait-subscribers", "-3"], "--wait-subscribers=-3.0"),
])
def test_bad_values_give_one_line_and_exit_2(bag, capsys, args, text):
    assert replay_cli.main([str(bag), *args]) == replay_cli.EXIT_USAGE
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("epw-replay: error: ") and text in err[0], err


def test_values_argparse_cannot_read_give_one_line_and_exit_2(bag):
    p = subprocess.run([sys.executable, str(ROOT / "scripts" / "replay.py"), str(bag),
                        "--wait-for-subscribers", "two"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and p.stdout == ""
    lines = p.stderr.strip().splitlines()
    assert lines == ["epw-replay: error: argument --wait-for-subscribers: invalid int value: "
                     "'two' (--help lists the options)"], p.stderr


def test_too_few_subscribers_within_the_timeout_exit_4_and_nothing_is_played(bag):
    lonely = f"/t{os.getpid()}/nobody_listens"
    env = dict(os.environ, ROS_DOMAIN_ID=str(next_domain()),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    p = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "replay.py"), str(bag), "--topics", "/epw/grade",
         "--remap", f"/epw/grade:={lonely}", "--wait-for-subscribers", "1",
         "--match-timeout", "0.5", "--discovery", "0"],
        capture_output=True, text=True, timeout=60, env=env)
    assert p.returncode == replay_cli.EXIT_NO_SUBSCRIBERS, p.stderr
    assert "published" not in p.stdout
    first, second = p.stderr.splitlines()
    assert first == (f"epw-replay: error: {lonely}: matched 0 of 0 subscription(s) seen in the "
                     "graph (at least 1 wanted): timed out"), p.stderr
    waited = re.fullmatch(r"epw-replay: error: fewer than --wait-for-subscribers 1 matched on "
                          r"1 topic\(s\) after ([0-9.]+) s; nothing played", second)
    assert waited and float(waited.group(1)) >= 0.5, p.stderr
