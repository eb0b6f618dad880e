#!/usr/bin/env python3
"""Benchmark the lockstep SIL against the raw cross-process rclpy round trip, in one run.

    scripts/bench_sil.py [--roundtrips 5000] [--scenario FILE] [--repeat 1] [--json FILE]

1. Round trip: two processes ping-pong one geometry_msgs/Vector3Stamped (reliable, depth
   1000), with the SIL's executor, environment and spin loop: once as message objects (plain
   rclpy), once as serialized bytes (``raw=True`` / ``publish(bytes)``, what the SIL nodes
   do).  Reported as round trips per second.
2. SIL: plant, trajectory, controller and recorder as separate processes on the paper
   scenario (default; 11.5 s at Ts = 1 ms), lockstep, recording every topic; the plant's own
   timing (first sample to last command) gives steps per second and the real-time factor.

Prints the figures, the ratio SIL steps/s : round trips/s (goal >= 50 %) and the real-time
factor (goal >= 1.0).  Each part runs ``--repeat`` times; the best run of each counts (the
machine is shared; the best is the least disturbed).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from epw_msgs_py.sil import SilConfig, SilRun, next_domain, sil_env  # noqa: E402


def pingpong_role(role: str, n: int, raw: bool) -> int:
    """One side of the ping-pong (a child process); the pinger prints round trips/s."""
    import rclpy
    import rclpy.executors
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.node import Node
    from rclpy.serialization import serialize_message

    from epw_msgs_py import contract as c
    from epw_msgs_py.nodekit import make_executor

    rclpy.init()
    node = Node(f"bench_{role}")
    qos = c.TOPICS[c.RIGHT_MOTOR_CMD_VOLTAGE].qos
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
            ex.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def pingpong(n: int, raw: bool, work: Path) -> float:
    """Round trips per second of a ping-pong between two processes."""
    env = sil_env(work, next_domain())
    me = [sys.executable, str(Path(__file__).resolve()), "--role"]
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
    from epw_msgs_py.bagread import open_bag

    with open_bag(work / "bag") as b:
        t["bag_messages"] = b.message_count
    return t


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--roundtrips", type=int, default=5000)
    ap.add_argument("--scenario", type=Path)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--json", type=Path, help="also write the figures there")
    ap.add_argument("--role", choices=("ping", "pong"), help=argparse.SUPPRESS)
    ap.add_argument("--raw", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.role:
        return pingpong_role(args.role, args.roundtrips, args.raw)
    res: dict[str, object] = {}
    with tempfile.TemporaryDirectory(prefix="epw_bench_") as tmp:
        work = Path(tmp)
        rt_msg = rt_raw = 0.0
        best: dict[str, float] | None = None
        for i in range(args.repeat):
            rt_msg = max(rt_msg, pingpong(args.roundtrips, False, work))
            rt_raw = max(rt_raw, pingpong(args.roundtrips, True, work))
            t = sil(args.scenario, work / f"sil{i}")
            if best is None or t["steps_per_s"] > best["steps_per_s"]:
                best = t
    assert best is not None
    steps = best["steps_per_s"]
    res = {
        "roundtrips_per_s_messages": rt_msg,
        "roundtrips_per_s_serialized": rt_raw,
        "sil_steps_per_s": steps,
        "sil_real_time_factor": best["real_time_factor"],
        "sil_steps": best["steps"],
        "sil_bag_messages": best["bag_messages"],
        "ratio_vs_messages": steps / rt_msg,
        "ratio_vs_serialized": steps / rt_raw,
        "ts_s": best["ts_s"],
    }
    print(f"round trip, message objects : {rt_msg:8.0f} /s ({1e6 / rt_msg:6.0f} us)")
    print(f"round trip, serialized bytes: {rt_raw:8.0f} /s ({1e6 / rt_raw:6.0f} us)")
    print(f"SIL lockstep with recording : {steps:8.0f} steps/s ({best['steps']:.0f} steps, "
          f"{best['bag_messages']:.0f} messages in the bag)")
    print(f"ratio SIL : round trip      : {steps / rt_msg:8.1%} (message objects), "
          f"{steps / rt_raw:.1%} (serialized); goal >= 50 %")
    print(f"real-time factor at Ts = {best['ts_s'] * 1e3:g} ms: {best['real_time_factor']:.2f}"
          " (goal >= 1.0)")
    if args.json:
        args.json.write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
