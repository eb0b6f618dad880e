#!/usr/bin/env python3
"""Benchmark the lockstep SIL against the raw cross-process rclpy round trip, in one run.

    benchmarks/bench_sil.py [--roundtrips 5000] [--scenario FILE] [--repeat 1] [--json FILE]
    benchmarks/bench_sil.py --live [--scenario FILE] [--repeat 3] [--json FILE]

1. Round trip: two processes ping-pong one geometry_msgs/Vector3Stamped (reliable, depth
   1000), with the SIL's executor, DDS environment and spin loop (the executor's own loop,
   ``spin_until_future_complete``), default OS scheduling: once as message objects (plain
   rclpy: the goal's baseline), once as serialized bytes (``raw=True`` /
   ``publish(bytes)``, what the SIL nodes do).  For reference also the message-object
   ping-pong with both processes pinned to one CPU (what the SIL does for plant and
   controller; see ``epw_sil.launcher.cpu_plan``).  Reported as round trips per second.
2. SIL: plant, trajectory, controller and recorder as separate processes on the paper
   scenario (default; 11.5 s at Ts = 1 ms), lockstep, recording every topic; the plant's own
   timing (first sample to last command) gives steps per second and the real-time factor.

Prints the figures, the ratio SIL steps/s : round trips/s (goal >= 80 %, floor 60 %) and the
real-time factor (goal >= 1.0).  The parts run interleaved ``--repeat`` times; the medians
count, and the ratio of each repetition (measured side by side) is printed too.

``--live``: the cost of ``epw-sil --live`` instead (:mod:`benchmarks.live_cost`): the same
recorded lockstep run without the bridge, with it idle, and with it watched (a dashboard feed
and a Foxglove client subscribed to every channel), interleaved; steps/s of each, their
ratios, and whether every bag holds the same messages as the run without it.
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

from epw_sil.launcher import SilConfig, SilRun, next_domain, sil_env


def pingpong_role(role: str, n: int, raw: bool) -> int:
    """One side of the ping-pong (a child process); the pinger prints round trips/s."""
    import rclpy
    import rclpy.executors
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.node import Node
    from rclpy.serialization import serialize_message
    from rclpy.task import Future

    from epw_msgs_py import contract as c
    from epw_nodekit.nodebase import make_executor

    if os.environ.get("EPW_BENCH_CPU"):
        os.sched_setaffinity(0, {int(os.environ["EPW_BENCH_CPU"])})
    rclpy.init()
    node = Node(f"bench_{role}")
    qos = c.TOPICS[c.DRIVE_COMMAND].qos
    out, inp = ("/bench/ping", "/bench/pong") if role == "ping" else ("/bench/pong", "/bench/ping")
    pub = node.create_publisher(Vector3Stamped, out, qos)
    msg: object = Vector3Stamped()
    if raw:
        msg = serialize_message(msg)
    state = {"k": 0, "t0": 0.0, "done": False}
    publish = pub.publish

    if role == "pong":
        def cb(m: object) -> None:
            publish(m)
    else:
        warm = 200

        def cb(m: object) -> None:
            k = state["k"] = state["k"] + 1
            if k == warm:
                state["t0"] = time.perf_counter()
            if k == warm + n:
                dt = time.perf_counter() - state["t0"]
                print(json.dumps({"roundtrips_per_s": n / dt, "us_per_roundtrip": dt / n * 1e6}),
                      flush=True)
                state["done"] = True
                return
            publish(m)

    sub = node.create_subscription(Vector3Stamped, inp, cb, qos, raw=raw)
    ex = make_executor()
    ex.add_node(node)
    deadline = time.monotonic() + 60
    if role == "ping":
        while pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1:
            ex.spin_once(timeout_sec=0.01)
        for _ in range(20):
            ex.spin_once(timeout_sec=0.01)
        publish(msg)
    try:
        while not state["done"] and time.monotonic() < deadline:
            ex.spin_until_future_complete(Future(), timeout_sec=0.05)  # the SIL nodes' loop
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def pingpong(n: int, raw: bool, work: Path, cpu: int | None = None) -> float:
    """Round trips per second of a ping-pong between two processes (both on CPU ``cpu``
    if given)."""
    env = sil_env(work, next_domain())
    if cpu is not None:
        env["EPW_BENCH_CPU"] = str(cpu)
    me = [sys.executable, "-m", "benchmarks.bench_sil", "--role"]
    flag = ["--raw"] if raw else []
    pong = subprocess.Popen([*me, "pong", *flag], env=env, stdout=subprocess.DEVNULL)
    try:
        out = subprocess.run([*me, "ping", "--roundtrips", str(n), *flag], env=env,
                             capture_output=True, text=True, timeout=120, check=True).stdout
    finally:
        pong.terminate()
        pong.wait(timeout=10)
    return json.loads(out.strip().splitlines()[-1])["roundtrips_per_s"]


def sil(scenario: Path | None, work: Path) -> dict[str, float]:
    """Timing of one recorded lockstep run."""
    logs = work / "logs"
    cfg = SilConfig(scenario=scenario, bag=work / "bag")
    with SilRun(cfg, logs, sil_env(logs, next_domain())) as run:
        codes = run.wait(timeout=600)
        if any(codes.values()):
            raise SystemExit(f"bench_sil: SIL run failed {codes}; logs in {logs}")
        t = run.timing()
    from epw_bag.opener import open_bag

    with open_bag(work / "bag") as b:
        t["bag_messages"] = b.message_count
    return t


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--roundtrips", type=int, default=5000)
    ap.add_argument("--scenario", type=Path)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--json", type=Path, help="also write the figures there")
    ap.add_argument("--live", action="store_true",
                    help="measure the cost of --live (steps/s without, idle, watched; bags)")
    ap.add_argument("--role", choices=("ping", "pong"), help=argparse.SUPPRESS)
    ap.add_argument("--raw", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.role:
        return pingpong_role(args.role, args.roundtrips, args.raw)
    if args.live:
        from benchmarks.live_cost import live_cost

        return live_cost(args.scenario, args.repeat, args.json)
    runs: list[dict[str, float]] = []
    first_cpu = min(os.sched_getaffinity(0))
    with tempfile.TemporaryDirectory(prefix="epw_bench_") as tmp:
        work = Path(tmp)
        for i in range(args.repeat):
            t = sil(args.scenario, work / f"sil{i}")
            rt_msg = pingpong(args.roundtrips, False, work)
            rt_raw = pingpong(args.roundtrips, True, work)
            rt_pin = pingpong(args.roundtrips, False, work, cpu=first_cpu)
            runs.append({**t, "rt_msg": rt_msg, "rt_raw": rt_raw, "rt_pin": rt_pin,
                         "ratio": t["steps_per_s"] / rt_msg})
            print(f"run {i + 1}: round trip {rt_msg:.0f} /s, SIL {t['steps_per_s']:.0f} steps/s,"
                  f" ratio {t['steps_per_s'] / rt_msg:.1%}", file=sys.stderr, flush=True)

    def med(key: str) -> float:
        return statistics.median(r[key] for r in runs)

    steps, rt_msg, rt_raw, rt_pin = med("steps_per_s"), med("rt_msg"), med("rt_raw"), med("rt_pin")
    last = runs[-1]
    res = {
        "repeat": args.repeat,
        "roundtrips_per_s_messages": rt_msg,
        "roundtrips_per_s_serialized": rt_raw,
        "roundtrips_per_s_messages_one_cpu": rt_pin,
        "sil_steps_per_s": steps,
        "sil_real_time_factor": med("real_time_factor"),
        "sil_steps": last["steps"],
        "sil_bag_messages": last["bag_messages"],
        "ratio_vs_messages": steps / rt_msg,
        "ratio_vs_messages_per_run": [r["ratio"] for r in runs],
        "ratio_vs_serialized": steps / rt_raw,
        "ratio_vs_messages_one_cpu": steps / rt_pin,
        "ts_s": last["ts_s"],
    }
    print(f"medians of {args.repeat} interleaved runs:")
    print(f"round trip, message objects : {rt_msg:8.0f} /s ({1e6 / rt_msg:6.0f} us)")
    print(f"round trip, serialized bytes: {rt_raw:8.0f} /s ({1e6 / rt_raw:6.0f} us)")
    print(f"round trip, both on one CPU : {rt_pin:8.0f} /s ({1e6 / rt_pin:6.0f} us; reference)")
    print(f"SIL lockstep with recording : {steps:8.0f} steps/s ({last['steps']:.0f} steps, "
          f"{last['bag_messages']:.0f} messages in the bag)")
    print(f"ratio SIL : round trip      : {steps / rt_msg:8.1%} (message objects; goal >= 80 %, "
          "floor 60 %; "
          f"per run {', '.join(f'{r:.0%}' for r in res['ratio_vs_messages_per_run'])}), "
          f"{steps / rt_raw:.1%} (serialized), {steps / rt_pin:.1%} (one CPU)")
    print(f"real-time factor at Ts = {last['ts_s'] * 1e3:g} ms: {res['sil_real_time_factor']:.2f}"
          " (goal >= 1.0)")
    if args.json:
        args.json.write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
