#!/usr/bin/env python3
"""Benchmark the ways an rclpy node can wait for its next message, side by side in one run.

    benchmarks/bench_wait.py [--roundtrips 5000] [--repeat 3] [--json FILE]

Two processes ping-pong one serialized ``/epw/drive/cmd_voltage``-sized message (the
contract's QoS: reliable, transient local, depth 1000), both sides waiting the same way:

- ``events``: rclpy's EventsExecutor, callbacks in its own loop
  (``spin_until_future_complete`` with a 50 ms timeout): the controller's and trajectory's wait;
- ``events_once``: the EventsExecutor returning to Python after each event
  (``spin_once``): the real-time plant's wait (it must look at its deadline);
- ``single``: rclpy's SingleThreadedExecutor (``spin_once``), rclpy's default;
- ``waitset``: a bare ``rcl`` wait set on the one subscription, then ``take`` until empty;
- ``poll``: ``take`` in a busy loop for up to 50 µs, then the wait set: a short spin before
  sleeping.

Prints round trips per second per way (median of ``--repeat`` interleaved rounds, each
round's figures and the ratio to ``events``) and the load average before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _bench_setup  # noqa: F401  (first: the project's venv and this checkout)

from epw_sil.launcher import next_domain, sil_env

WAYS = ("events", "events_once", "single", "waitset", "poll")
POLL_S = 50e-6  # s of busy polling before the wait set blocks (``poll``)


def _role(role: str, way: str, n: int) -> int:
    """One side of the ping-pong (a child process); the pinger prints round trips/s."""
    import rclpy
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    from rclpy.node import Node
    from rclpy.task import Future

    from epw_msgs_py import codec
    from epw_msgs_py import contract as c

    rclpy.init()
    node = Node(f"wait_{role}")
    spec = c.TOPICS[c.DRIVE_COMMAND]
    out, inp = ("/bench/ping", "/bench/pong") if role == "ping" else ("/bench/pong", "/bench/ping")
    pub = node.create_publisher(spec.msg_class, out, spec.qos)
    data = codec.drive_command(0, (1.0, 2.0), (3.0, 4.0))
    publish = pub.publish
    state = {"k": 0, "t0": 0.0, "done": False}
    warm = 200

    def on_msg(m: object) -> None:
        if role == "pong":
            publish(m)
            return
        k = state["k"] = state["k"] + 1
        if k == warm:
            state["t0"] = time.perf_counter()
        if k == warm + n:
            dt = time.perf_counter() - state["t0"]
            print(json.dumps({"roundtrips_per_s": n / dt}), flush=True)
            state["done"] = True
            return
        publish(m)

    sub = node.create_subscription(spec.msg_class, inp, on_msg, spec.qos, raw=True)
    deadline = time.monotonic() + 120
    if way in ("events", "events_once", "single"):
        if way == "single":
            from rclpy.executors import SingleThreadedExecutor as Executor
        else:
            from rclpy.experimental.events_executor import EventsExecutor as Executor
        ex = Executor()
        ex.add_node(node)

        def wait() -> None:
            if way == "events":
                ex.spin_until_future_complete(Future(), timeout_sec=0.05)
            else:
                ex.spin_once(timeout_sec=0.05)
    else:
        ws = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, node.context.handle)
        handle, cls = sub.handle, sub.msg_type

        def drain() -> bool:
            got = False
            while (m := handle.take_message(cls, True)) is not None:
                on_msg(m[0])
                got = True
            return got

        def wait() -> None:
            if way == "poll":
                t_end = time.perf_counter() + POLL_S
                while time.perf_counter() < t_end:
                    if drain():
                        return
            ws.clear_entities()
            ws.add_subscription(handle)
            ws.wait(50_000_000)
            drain()
    if role == "ping":
        while pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1:
            time.sleep(0.01)
        time.sleep(0.2)
        publish(data)
    while not state["done"] and time.monotonic() < deadline and rclpy.ok():
        try:
            wait()
        except Exception:  # noqa: BLE001 (the pinger ended: the context is shut down)
            break
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def pingpong(way: str, n: int, work: Path) -> float:
    """Round trips per second with both sides waiting ``way``."""
    env = sil_env(work, next_domain())
    me = [sys.executable, "-m", "benchmarks.bench_wait", "--way", way, "--role"]
    pong = subprocess.Popen([*me, "pong"], env=env, stdout=subprocess.DEVNULL)
    try:
        out = subprocess.run([*me, "ping", "--roundtrips", str(n)], env=env,
                             capture_output=True, text=True, timeout=180, check=True).stdout
    finally:
        pong.terminate()
        pong.wait(timeout=10)
    return json.loads(out.strip().splitlines()[-1])["roundtrips_per_s"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--roundtrips", type=int, default=5000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", type=Path, help="also write the figures there")
    ap.add_argument("--role", choices=("ping", "pong"), help=argparse.SUPPRESS)
    ap.add_argument("--way", choices=WAYS, default="events", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.role:
        return _role(args.role, args.way, args.roundtrips)
    load0 = os.getloadavg()
    rounds: list[dict[str, float]] = []
    with tempfile.TemporaryDirectory(prefix="epw_bench_wait_") as tmp:
        for i in range(args.repeat):
            order = WAYS if i % 2 == 0 else tuple(reversed(WAYS))
            r = {w: pingpong(w, args.roundtrips, Path(tmp) / f"{i}_{w}") for w in order}
            rounds.append(r)
            print(f"round {i + 1}: " + ", ".join(f"{w} {r[w]:.0f}/s" for w in WAYS),
                  file=sys.stderr, flush=True)
    load1 = os.getloadavg()
    med = {w: statistics.median(r[w] for r in rounds) for w in WAYS}
    print(f"load average before {load0[0]:.2f}, after {load1[0]:.2f}; {args.roundtrips} round "
          f"trips x {args.repeat} interleaved rounds")
    print(f"{'wait':12s} {'round trips/s':>14s} {'us':>6s} {'vs events':>10s}  rounds")
    for w in WAYS:
        print(f"{w:12s} {med[w]:14.0f} {1e6 / med[w]:6.0f} {med[w] / med['events']:10.2f}  "
              + ", ".join(f"{r[w]:.0f}" for r in rounds))
    if args.json:
        args.json.write_text(json.dumps({"median": med, "rounds": rounds, "load": [load0, load1]},
                                        indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
