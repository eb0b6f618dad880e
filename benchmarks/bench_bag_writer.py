#!/usr/bin/env python3
"""Benchmark the MCAP bag writers side by side, in one run.

    benchmarks/bench_bag_writer.py [--messages 161130] [--size 120] [--repeat 3] [--sil-repeat 1]
                         [--scenario FILE] [--no-sil] [--json FILE]

The writers: foxglove-sdk's ``MCAPWriter`` (``foxglove``, Rust) and the ``mcap`` package's
Python writer (``mcap``); zstd chunks of 768 KiB each.

1. Library call: ``--messages`` messages of ``--size`` bytes (distinct CDR-like payloads,
   round robin over 14 channels, log times 1 µs apart) through each writer's own message call,
   from opening the file to closing it.  µs a message, CPU (process) and wall time.
2. ``Rosbag2Writer.write`` with each backend (what ``simulate.py`` and the recorder call):
   the same messages on the contract's 14 topics.
3. Recorder path: a lockstep SIL (plant, trajectory, controller and recorder processes, the
   paper scenario by default) recorded with each backend (``EPW_BAG_WRITER``): the recorder
   process's CPU time from the plant's first step to its exit (read from ``/proc``) per
   recorded message, rclpy's callback and the executor included, and the SIL's steps/s.

The parts run interleaved (``--repeat`` rounds of 1 and 2, ``--sil-repeat`` rounds of 3, the
writers' order rotating); medians count, ratios are to the ``mcap`` package's writer.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import struct
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import _bench_setup  # noqa: F401  (first: the project's venv and this checkout)

WRITERS = ("foxglove", "mcap")
BASE = "mcap"
CHUNK = 768 * 1024
CHANNELS = 14


def payloads(n: int, size: int) -> list[bytes]:
    """``n`` distinct CDR-like messages of ``size`` bytes (encapsulation, stamp, doubles):
    as compressible as a SIL's messages, not as a repeated or random one."""
    if size < 16:
        raise SystemExit(f"bench_bag_writer: --size {size}: must be >= 16 bytes")
    k = (size - 12) // 8
    pad = bytes(size - 12 - 8 * k)
    fmt = struct.Struct(f"<4sII{k}d")
    return [fmt.pack(b"\0\1\0\0", i // 1000, i % 1000 * 1000,
                     *(math.sin(i * 1e-3 + j) * (j + 1) for j in range(k))) + pad
            for i in range(n)]


def _foxglove(path: Path, msgs: list[bytes]) -> None:
    import foxglove
    from foxglove.mcap import MCAPCompression, MCAPWriteOptions

    ctx = foxglove.Context()
    opts = MCAPWriteOptions(profile="ros2", compression=MCAPCompression.Zstd, chunk_size=CHUNK,
                            compression_level=1, compression_threads=0)
    w = foxglove.open_mcap(path, context=ctx, writer_options=opts)
    schema = foxglove.Schema(name="bench/msg/M", encoding="ros2msg", data=b"uint8[] data")
    logs = [foxglove.Channel(f"/bench/{c}", schema=schema, message_encoding="cdr",
                             context=ctx).base.log for c in range(CHANNELS)]
    for i, data in enumerate(msgs):
        logs[i % CHANNELS](data, i * 1000)
    w.close()


def _mcap(path: Path, msgs: list[bytes]) -> None:
    from mcap.writer import CompressionType, Writer

    with open(path, "xb", buffering=1 << 20) as f:
        w = Writer(f, chunk_size=CHUNK, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library="bench")
        sid = w.register_schema(name="bench/msg/M", encoding="ros2msg", data=b"uint8[] data")
        cids = [w.register_channel(topic=f"/bench/{c}", message_encoding="cdr",
                                   schema_id=sid) for c in range(CHANNELS)]
        add = w.add_message
        seqs = [0] * CHANNELS
        for i, data in enumerate(msgs):
            c = i % CHANNELS
            seqs[c] += 1
            add(cids[c], i * 1000, data, i * 1000, seqs[c])
        w.finish()


LIBRARY: dict[str, Callable[[Path, list[bytes]], None]] = {
    "foxglove": _foxglove, "mcap": _mcap}


def _rosbag2(backend: str) -> Callable[[Path, list[bytes]], None]:
    def run(path: Path, msgs: list[bytes]) -> None:
        from epw_bag.writer import Rosbag2Writer
        from epw_msgs_py import contract

        with Rosbag2Writer(path, backend=backend) as w:
            w.add_contract_topics()
            write = w.write
            names = list(contract.TOPICS)[:CHANNELS]
            k = len(names)
            for i, data in enumerate(msgs):
                write(names[i % k], data, i * 1000, strict=False)
    return run


def timed(fn: Callable[[Path, list[bytes]], None], path: Path,
          msgs: list[bytes]) -> tuple[float, float]:
    """(CPU µs, wall µs) a message of ``fn(path, msgs)``."""
    c0, w0 = time.process_time(), time.perf_counter()
    fn(path, msgs)
    c1, w1 = time.process_time(), time.perf_counter()
    return (c1 - c0) / len(msgs) * 1e6, (w1 - w0) / len(msgs) * 1e6


def _cpu_s(pid: int) -> float | None:
    """utime + stime (s) of process ``pid`` (also of a zombie), None once it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def sil(backend: str, scenario: Path | None, work: Path) -> dict[str, float]:
    """One recorded lockstep run with ``backend``: recorder CPU µs a message, steps/s."""
    from epw_bag.opener import open_bag
    from epw_sil.launcher import SilConfig, SilRun, next_domain, sil_env

    logs = work / "logs"
    env = sil_env(logs, next_domain())
    env["EPW_BAG_WRITER"] = backend
    cfg = SilConfig(scenario=scenario, bag=work / "bag")
    marks: dict[str, float] = {}
    with SilRun(cfg, logs, env) as run:
        pid = run.procs["recorder"].pid
        done = threading.Event()

        def watch() -> None:  # the recorder's CPU time at the first step and at its end
            while not done.is_set():
                t = _cpu_s(pid)
                if t is None:
                    return
                if "start" not in marks and run.plant_started():
                    marks["start"] = t
                marks["end"] = t
                time.sleep(0.01)

        th = threading.Thread(target=watch, daemon=True)
        th.start()
        try:
            codes = run.wait(timeout=900)
        finally:
            done.set()
            th.join()
        if any(codes.values()):
            raise SystemExit(f"bench_bag_writer: SIL run failed {codes}; logs in {logs}")
        timing = run.timing()
    with open_bag(work / "bag") as b:
        n = b.message_count
    cpu = marks["end"] - marks.get("start", 0.0)
    return {"recorder_cpu_us": cpu / n * 1e6, "steps_per_s": timing["steps_per_s"],
            "messages": n}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--messages", type=int, default=161_130)
    ap.add_argument("--size", type=int, default=120, help="bytes a message")
    ap.add_argument("--repeat", type=int, default=3, help="rounds of parts 1 and 2")
    ap.add_argument("--sil-repeat", type=int, default=1, help="rounds of part 3")
    ap.add_argument("--scenario", type=Path, help="scenario of the SIL runs (default: paper)")
    ap.add_argument("--no-sil", action="store_true", help="skip part 3")
    ap.add_argument("--json", type=Path, help="also write the figures there")
    args = ap.parse_args(argv)
    if args.messages < CHANNELS or args.repeat < 1 or args.sil_repeat < 1:
        print("bench_bag_writer: --messages must be >= 14, --repeat and --sil-repeat >= 1",
              file=sys.stderr)
        return 2
    if args.scenario is not None and not args.scenario.is_file():
        print(f"bench_bag_writer: --scenario {args.scenario}: no such file", file=sys.stderr)
        return 2
    msgs = payloads(args.messages, args.size)
    parts: dict[str, dict[str, Callable[[Path, list[bytes]], None]]] = {
        "library": LIBRARY, "rosbag2": {w: _rosbag2(w) for w in WRITERS}}
    runs: dict[str, dict[str, list[Any]]] = {p: {w: [] for w in WRITERS} for p in parts}
    runs["sil"] = {w: [] for w in WRITERS}
    with tempfile.TemporaryDirectory(prefix="epw_bench_writer_") as tmp:
        work = Path(tmp)
        k = 0
        for fns in parts.values():  # warm-up: imports, definitions, caches
            for w in WRITERS:
                k += 1
                fns[w](work / f"{k}.mcap", msgs[:2000])
        for r in range(args.repeat):
            order = WRITERS[r % 2:] + WRITERS[:r % 2]
            for part, fns in parts.items():
                for w in order:
                    k += 1
                    path = work / f"{k}"
                    if part == "library":
                        path = path.with_suffix(".mcap")
                    runs[part][w].append(timed(fns[w], path, msgs))
            print(f"round {r + 1}: " + ", ".join(
                f"{p} {w} {runs[p][w][-1][0]:.2f}" for p in parts for w in WRITERS)
                + " (CPU µs/message)", file=sys.stderr, flush=True)
        if not args.no_sil:
            for r in range(args.sil_repeat):
                for w in WRITERS[r % 2:] + WRITERS[:r % 2]:
                    k += 1
                    res = sil(w, args.scenario, work / f"sil{k}")
                    runs["sil"][w].append(res)
                    print(f"SIL {r + 1} {w}: recorder {res['recorder_cpu_us']:.1f} CPU µs/"
                          f"message, {res['steps_per_s']:.0f} steps/s", file=sys.stderr,
                          flush=True)
    return report(args, runs)


def report(args: argparse.Namespace, runs: dict[str, dict[str, list[Any]]]) -> int:
    def med(part: str, w: str, i: int | str) -> float:
        return statistics.median(r[i] for r in runs[part][w])

    res: dict[str, Any] = {"messages": args.messages, "size": args.size,
                           "repeat": args.repeat, "runs": runs}
    print(f"{args.messages} messages of {args.size} B, zstd chunks of {CHUNK // 1024} KiB; "
          f"medians of {args.repeat} interleaved rounds; µs a message (ratio to mcap)")
    print(f"{'writer':10} {'library CPU':>16} {'library wall':>13} {'Rosbag2Writer CPU':>20}"
          + ("" if args.no_sil else f" {'recorder CPU (SIL)':>22} {'SIL steps/s':>12}"
             f" {'recorded':>9}"))
    for w in WRITERS:
        lib, wall, rb = med("library", w, 0), med("library", w, 1), med("rosbag2", w, 0)
        base_lib, base_rb = med("library", BASE, 0), med("rosbag2", BASE, 0)
        res[w] = {"library_cpu_us": lib, "library_wall_us": wall, "rosbag2_cpu_us": rb}
        line = (f"{w:10} {lib:8.2f} ({lib / base_lib:4.2f}x) {wall:13.2f} "
                f"{rb:11.2f} ({rb / base_rb:4.2f}x)")
        if not args.no_sil:
            rec, steps = med("sil", w, "recorder_cpu_us"), med("sil", w, "steps_per_s")
            base_rec = med("sil", BASE, "recorder_cpu_us")
            n = med("sil", w, "messages")
            res[w].update(recorder_cpu_us=rec, sil_steps_per_s=steps, recorded_messages=n)
            line += f" {rec:13.1f} ({rec / base_rec:4.2f}x) {steps:12.0f} {n:9.0f}"
        print(line)
    if args.json:
        args.json.write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
