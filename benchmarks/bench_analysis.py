#!/usr/bin/env python3
"""Analysis throughput against rosbags' plain read of the same bag, side by side.

    benchmarks/bench_analysis.py [--bag BAG] [--rounds N] [--figures]

Per round, interleaved (the order alternates from round to round): (a) rosbags' AnyReader
with the ROS2_JAZZY typestore iterating and deserializing every message of the bag; (b) the
analysis pass of ``epw_analysis.load.analyze_bag`` (every message read, the project's
topics decoded, exact metrics, envelopes; no figures).  Rates are the bag's total message
count over the wall time; the medians are compared with the goal ratio 0.5.  Without
``--bag`` the paper scenario is simulated into a temporary bag first.  ``--figures`` also
times one full report with figures.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import _bench_setup  # noqa: F401  (first: the project's venv and this checkout)

from epw_analysis.load import analyze_bag
from epw_analysis.report import write_report
from epw_bag.opener import open_bag
from epw_msgs_py.codec import message_end

GOAL = 0.5


def rosbags_read(bag: Path) -> int:
    """Iterate and deserialize every message with rosbags; returns the message count."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS2_JAZZY)
    n = 0
    with AnyReader([bag], default_typestore=typestore) as reader:
        deserialize = reader.deserialize
        for conn, _t, raw in reader.messages():
            deserialize(raw, conn.msgtype)
            n += 1
    return n


def analysis_read(bag: Path) -> int:
    run = analyze_bag(bag)
    if not run.samples:
        raise SystemExit(f"bench_analysis.py: {bag}: no samples analysed ({run.missing})")
    return run.messages_read


def make_bag(tmp: Path) -> Path:
    """The paper scenario (FSMC) simulated into ``tmp/fsmc``."""
    from epw_sil.cli import simulate

    out = tmp / "fsmc"
    if simulate.main(["--out", str(out), "--quiet"]) != 0:
        raise SystemExit("bench_analysis.py: simulate.py failed")
    return out


def readable_by_rosbags(bag: Path, tmp: Path) -> Path:
    """``bag`` itself, or a copy with payloads cut to their CDR length if rosbags rejects
    trailing bytes in it (bags written before convert.serialize trimmed them)."""
    try:
        rosbags_read(bag)
        return bag
    except Exception as err:  # rosbags raises its own error types
        print(f"rosbags cannot read {bag} as written ({err}); benchmarking both on a copy "
              "with payloads cut to their CDR length")
    from epw_bag.writer import Rosbag2Writer

    out = tmp / "trimmed"
    with open_bag(bag) as src, Rosbag2Writer(out) as dst:
        for name, info in src.topics.items():
            dst.add_topic(name, info.type, list(info.offered_qos_profiles) or None)
        types = {n: i.type for n, i in src.topics.items()}
        for topic, lt, data in src.messages():
            end = message_end(data, types[topic])
            dst.write(topic, data if end is None else data[:end], lt)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bag", type=Path, help="bag to read (default: simulate one)")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds (default 5)")
    ap.add_argument("--figures", action="store_true", help="also time a report with figures")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="epw_bench_") as tmpdir:
        tmp = Path(tmpdir)
        bag = args.bag or make_bag(tmp)
        bag = readable_by_rosbags(bag, tmp)
        with open_bag(bag) as b:
            total = b.message_count
            size = b.size
        print(f"bag: {bag} ({total} messages, {size / 1e6:.1f} MB)")
        times: dict[str, list[float]] = {"rosbags": [], "analysis": []}
        funcs = {"rosbags": rosbags_read, "analysis": analysis_read}
        used = 0
        for r in range(max(1, args.rounds)):
            order = ("rosbags", "analysis") if r % 2 == 0 else ("analysis", "rosbags")
            for name in order:
                t0 = time.perf_counter()
                n = funcs[name](bag)
                times[name].append(time.perf_counter() - t0)
                if name == "analysis":
                    used = n
        med = {k: statistics.median(v) for k, v in times.items()}
        rate = {k: total / v for k, v in med.items()}
        for k in ("rosbags", "analysis"):
            spread = ", ".join(f"{t:.3f}" for t in times[k])
            print(f"{k:<9} median {med[k]:.3f} s  {rate[k] / 1e3:8.1f}k msgs/s  (runs: {spread} s)")
        print(f"analysis decoded {used} of {total} messages (the topics it needs); rate above "
              "is over all messages of the bag")
        ratio = rate["analysis"] / rate["rosbags"]
        verdict = "meets" if ratio >= GOAL else "MISSES"
        print(f"ratio analysis / rosbags = {ratio:.2f} ({verdict} the goal {GOAL})")
        if args.figures:
            t0 = time.perf_counter()
            run = analyze_bag(bag)
            t1 = time.perf_counter()
            write_report(run, tmp / "report")
            t2 = time.perf_counter()
            print(f"full report: analysis {t1 - t0:.3f} s + figures and tables "
                  f"{t2 - t1:.3f} s = {t2 - t0:.3f} s")
    return 0 if ratio >= GOAL else 1


if __name__ == "__main__":
    sys.exit(main())
