#!/usr/bin/env python3
"""Benchmark the offline simulation of the paper scenario (FSMC, Ts = 1 ms).

    benchmarks/bench_offline.py [--repeat N] [--with-bag]

Reports wall time and real-time factor (simulated s per wall s) of the core loop, best and
median of N runs, and, with ``--with-bag``, the same run writing the full bag, side by side
(interleaved, so load on the machine hits both alike). Goal: core ≥ 20x real time.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import _bench_setup  # noqa: F401  (first: the project's venv and this checkout)

from epw_sil.cli import simulate
from epw_sim.offline import run
from epw_sim.scenario import load_scenario


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--with-bag", action="store_true", help="also time the run writing a bag")
    args = ap.parse_args(argv)
    scn = load_scenario().with_overrides(controller="fsmc", ts=0.001)
    core: list[float] = []
    bag: list[float] = []
    run(scn)  # warm-up (imports, fuzzy table)
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeat):
            t0 = time.perf_counter()
            run(scn)
            core.append(time.perf_counter() - t0)
            if args.with_bag:
                sink = simulate.BagSink(Path(tmp) / f"b{i}", "zstd")
                t0 = time.perf_counter()
                simulate.simulate(scn, sink)
                sink.writer.close()
                bag.append(time.perf_counter() - t0)
    print(f"paper scenario, FSMC, Ts = {scn.ts * 1e3:g} ms, {scn.duration:g} s simulated, "
          f"RK4 x{scn.substeps} sub-steps, {args.repeat} runs")
    for name, xs in (("core loop", core), ("with bag", bag)):
        if not xs:
            continue
        best, med = min(xs), statistics.median(xs)
        print(f"{name:<10} wall best {best:.3f} s  median {med:.3f} s   "
              f"real-time factor best {scn.duration / best:.1f}  median {scn.duration / med:.1f}")
    if bag:
        print(f"bag writing costs x{statistics.median(bag) / statistics.median(core):.2f} "
              f"the core loop (median ratio)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
