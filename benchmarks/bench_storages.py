#!/usr/bin/env python3
"""Analysis time of one bag in each storage, side by side.

    benchmarks/bench_storages.py [--bag BAG] [--rounds N]

The bag (default: the paper scenario simulated into a temporary folder, MCAP as the project
writes it) is copied by rosbags' writer into sqlite3, sqlite3 with MESSAGE zstd compression
and FILE-compressed ``.mcap.zstd``.  Per round, in an order that rotates, each copy is
analysed by ``epw_analysis.load.analyze_bag``; the medians of wall and CPU time (the
latter less disturbed by other load) are printed with their ratio to the MCAP original,
and every copy's result must equal the original's (exit 1 if not).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import _bench_setup  # noqa: F401  (first: the project's venv and this checkout)
from testdata import rosbags_copy

from epw_analysis.load import analyze_bag
from epw_bag.opener import open_bag

COPIES = {"sqlite3": ("sqlite3", ""), "sqlite3+message-zstd": ("sqlite3", "message"),
          "mcap.zstd (FILE)": ("mcap", "file")}


def _result(bag: Path) -> dict[str, Any]:
    j = analyze_bag(bag).to_json()
    for key in ("bag", "label", "analysis_time_s"):
        j.pop(key)
    return j


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--bag", type=Path, help="bag to copy (default: simulate the paper run)")
    ap.add_argument("--rounds", type=int, default=3, help="rounds (default 3)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="epw_bench_") as tmpdir:
        tmp = Path(tmpdir)
        bag = args.bag
        if bag is None:
            from epw_sil.cli import simulate

            bag = tmp / "mcap"
            if simulate.main(["--out", str(bag), "--quiet"]) != 0:
                raise SystemExit("bench_storages.py: simulate.py failed")
        bags = {"mcap": bag}
        for name, (storage, mode) in COPIES.items():
            bags[name] = rosbags_copy(bag, tmp / f"copy{len(bags)}", storage=storage,
                                      compression=mode)
        with open_bag(bag) as b:
            total = b.message_count
        sizes = {k: sum(f.stat().st_size for f in v.iterdir()) for k, v in bags.items()}
        print(f"bag: {bag} ({total} messages)")
        want = _result(bag)
        same = {k: _result(v) == want for k, v in bags.items()}
        times: dict[str, list[float]] = {k: [] for k in bags}
        cpu: dict[str, list[float]] = {k: [] for k in bags}
        names = list(bags)
        for r in range(max(1, args.rounds)):
            for name in names[r % len(names):] + names[:r % len(names)]:
                t0, c0 = time.perf_counter(), time.process_time()
                analyze_bag(bags[name])
                times[name].append(time.perf_counter() - t0)
                cpu[name].append(time.process_time() - c0)
        med = {k: statistics.median(v) for k, v in times.items()}
        mcpu = {k: statistics.median(v) for k, v in cpu.items()}
        for k in names:
            print(f"{k:<21} {sizes[k] / 1e6:5.1f} MB  analysis median {med[k]:.3f} s wall "
                  f"(x{med[k] / med['mcap']:.2f} of mcap), {mcpu[k]:.3f} s CPU "
                  f"(x{mcpu[k] / mcpu['mcap']:.2f})  "
                  f"{'same result' if same[k] else 'RESULT DIFFERS'}")
    return 0 if all(same.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
