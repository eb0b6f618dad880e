#!/usr/bin/env python3
"""Replay into a subscriber slower than the replay: what arrives, how long the replay waited.

    benchmarks/bench_replay_slow.py [--runs 5] [--rate 5] [--work-ms 0.4] [--bag BAG]
                                    [--json FILE]

The paper run's bag (``epw-simulate``, 11,501 samples a topic; ``--bag`` takes another) is
replayed whole by ``scripts/replay.py --rate R`` into an outside rclpy subscriber of
``/epw/wheel_states`` in this process (reliable, volatile, KEEP_LAST depth 12,000, a
SingleThreadedExecutor spinning before the replay starts, each callback busy ``--work-ms``
of CPU).  Per round, interleaved, on a fresh ROS domain each:

- ``slow, waits``: the slow subscriber, the replay's defaults (it waits for reliable
  subscribers' acknowledgements every 500 messages);
- ``slow, no waits``: the same with ``--ack-every 0`` (``ros2 bag play``'s behaviour);
- ``fast, waits`` and ``fast, no waits``: a subscriber that does no work, to compare the
  replay's pace with and without the waits.

Per run: messages delivered of the bag's, whether in order, the replay's wall time (its own
``published ... in S s``) and how long it waited (its ``waited S s`` line).  Exit 0 when every
``slow, waits`` run delivered everything in order.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import _bench_setup  # noqa: F401  (first: the project's venv and this checkout)

from epw_bag.opener import open_bag
from epw_msgs_py import contract as c
from epw_sil.launcher import ROOT, next_domain

MODES = (("slow, waits", True, []), ("slow, no waits", True, ["--ack-every", "0"]),
         ("fast, waits", False, []), ("fast, no waits", False, ["--ack-every", "0"]))


def paper_bag(out: Path) -> Path:
    from epw_sil.cli import simulate

    bag = out / "paper"
    if simulate.main(["--out", str(bag), "--quiet"]) != 0:
        raise SystemExit("epw-simulate failed")
    return bag


def one_run(bag: Path, want: list[bytes], rate: float, work_s: float,
            extra: list[str]) -> dict[str, object]:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    domain = next_domain()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("slow_subscriber", context=ctx)
    got: list[bytes] = []
    done = threading.Event()
    clock = time.perf_counter

    def cb(data: bytes) -> None:
        got.append(bytes(data))
        if work_s:
            end = clock() + work_s
            while clock() < end:
                pass
        if len(got) >= len(want):
            done.set()

    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=12_000,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    node.create_subscription(c.topic(c.WHEEL_STATES).msg_class, c.WHEEL_STATES, cb, qos,
                             raw=True)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    spinner = threading.Thread(target=ex.spin, daemon=True)
    spinner.start()
    try:
        time.sleep(1.0)  # (the subscriber runs first, as the measurement)
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
        p = subprocess.run([sys.executable, str(ROOT / "scripts" / "replay.py"), str(bag),
                            "--rate", f"{rate:g}", *extra], capture_output=True, text=True,
                           timeout=300, env=env)
        if p.returncode != 0:
            raise SystemExit(f"replay failed ({p.returncode}):\n{p.stderr}")
        done.wait(timeout=len(want) * work_s * 1.5 + 5.0)  # (what is still queued)
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        spinner.join(timeout=5)
    m = re.search(r"published \d+ messages .* in ([0-9.]+) s", p.stdout)
    w = re.search(r"^waited ([0-9.]+) s in (\d+) pause", p.stdout, re.M)
    n = len(got)
    it = iter(want)
    in_order = all(any(d == r for r in it) for d in got)
    return {"delivered": n, "of": len(want), "in_order": in_order,
            "complete": n == len(want) and got == want,
            "wall_s": float(m.group(1)) if m else float("nan"),
            "waited_s": float(w.group(1)) if w else 0.0,
            "pauses": int(w.group(2)) if w else 0}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=5, help="rounds (default 5)")
    ap.add_argument("--rate", type=float, default=5.0, help="replay --rate (default 5)")
    ap.add_argument("--work-ms", type=float, default=0.4,
                    help="CPU per message of the slow subscriber (default 0.4 ms)")
    ap.add_argument("--bag", type=Path, help="bag to replay (default: a fresh paper run)")
    ap.add_argument("--json", type=Path, help="also write the figures there")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench_replay_") as tmp:
        bag = args.bag or paper_bag(Path(tmp))
        with open_bag(bag) as b:
            want = [bytes(d) for _, _, d in b.messages([c.WHEEL_STATES])]
        print(f"bag {bag}: {len(want)} {c.WHEEL_STATES}; --rate {args.rate:g}, slow "
              f"subscriber {args.work_ms:g} ms a message; load {os.getloadavg()[0]:.2f}")
        results: dict[str, list[dict[str, object]]] = {m[0]: [] for m in MODES}
        for k in range(args.runs):
            for name, slow, extra in MODES:
                r = one_run(bag, want, args.rate, args.work_ms * 1e-3 if slow else 0.0, extra)
                results[name].append(r)
                print(f"round {k + 1} {name:15s} {r['delivered']:>6}/{r['of']} "
                      f"{'in order' if r['in_order'] else 'OUT OF ORDER'}, replay "
                      f"{r['wall_s']:.3f} s, waited {r['waited_s']:.3f} s in {r['pauses']} "
                      "pause(s)", flush=True)
    print("\n| mode | runs complete (100 %, in order) | delivered | replay wall s (median) "
          "| waited s |\n|---|---|---|---|---|")
    for name, rs in results.items():
        full = sum(bool(r["complete"]) for r in rs)
        delivered = ", ".join(str(r["delivered"]) for r in rs)
        wall = statistics.median(float(r["wall_s"]) for r in rs)  # type: ignore[arg-type]
        waited = ", ".join(f"{float(r['waited_s']):.2f}" for r in rs)  # type: ignore[arg-type]
        print(f"| {name} | {full} / {len(rs)} | {delivered} | {wall:.3f} | {waited} |")
    print(f"load {os.getloadavg()[0]:.2f}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    ok = all(r["complete"] for r in results["slow, waits"])
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
