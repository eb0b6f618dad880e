#!/usr/bin/env python3
"""The project's MCAP reader beside the ``mcap`` library's, side by side in one run, on a
bag of every contract topic (default 10,742 samples: 161,130 messages, as the paper run):

- opening (summary checked against the message indexes, as the reader does, and without);
- reading every message in log-time order;
- salvage of the same file cut off at 19 points: complete messages each reader gives.

Usage: benchmarks/bench_bag_read.py [--steps N] [--repeat K]
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

import _bench_setup  # noqa: F401  (first: the project's venv and this checkout)
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from testdata import write_sample_bag

from epw_bag import mcap_reader
from epw_bag.mcap_reader import McapFile


def _best(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def _ours_open(path: Path) -> None:
    McapFile(path).close()


def _ours_open_unchecked(path: Path) -> None:
    real = mcap_reader.McapFile._summary_agrees
    mcap_reader.McapFile._summary_agrees = lambda self, info: True
    try:
        McapFile(path).close()
    finally:
        mcap_reader.McapFile._summary_agrees = real


def _ours_read(path: Path) -> int:
    with McapFile(path) as m:
        return sum(1 for _ in m.iter_messages())


def _lib_read(path: Path) -> int:
    with open(path, "rb") as f:
        return sum(1 for _ in make_reader(f).iter_messages(log_time_order=True))


def _lib_salvage(path: Path) -> tuple[int, int]:
    """Messages the library's seeking and streaming readers yield from a cut file before
    they raise (the exception caught)."""
    counts = []
    for seeking in (True, False):
        n = 0
        try:
            with open(path, "rb") as f:
                if seeking:
                    for _ in make_reader(f).iter_messages():
                        n += 1
                else:
                    for rec in StreamReader(f).records:
                        n += type(rec).__name__ == "Message"
        except Exception:  # noqa: BLE001, S110 - how far it gets is the finding
            pass
        counts.append(n)
    return counts[0], counts[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    ap.add_argument("--steps", type=int, default=10_742)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "bench"
        write_sample_bag(bag, steps=args.steps)
        path = bag / "bench_0.mcap"
        n = _ours_read(path)
        assert n == _lib_read(path)
        t_open = _best(lambda: _ours_open(path), args.repeat)
        t_open0 = _best(lambda: _ours_open_unchecked(path), args.repeat)
        t_ours = _best(lambda: _ours_read(path), args.repeat)
        t_lib = _best(lambda: _lib_read(path), max(1, args.repeat // 2))
        cut = Path(tmp) / "cut.mcap"
        data = path.read_bytes()
        ours_salvaged = seek_salvaged = stream_salvaged = 0
        for k in range(1, 20):  # cut at 5 %, 10 %, ... 95 % of the file
            cut.write_bytes(data[: len(data) * k // 20])
            with McapFile(cut, tolerant=True) as m:
                ours_salvaged += sum(1 for _ in m.iter_messages())
            seek, stream = _lib_salvage(cut)
            seek_salvaged += seek
            stream_salvaged += stream
    print(f"{n} messages, {len(data) / 2**20:.1f} MiB")
    print(f"open: {t_open * 1e3:.1f} ms with the summary checked against the message indexes, "
          f"{t_open0 * 1e3:.1f} ms without")
    print(f"read all in log-time order: ours {t_ours:.3f} s, mcap make_reader {t_lib:.3f} s "
          f"(ratio {t_lib / t_ours:.1f})")
    print(f"cut at 5, 10, ... 95 %: ours salvages {ours_salvaged} messages in all, mcap's "
          f"streaming reader {stream_salvaged} (exception caught; ours "
          f"{100 * (ours_salvaged / stream_salvaged - 1):.1f} % more: the cut chunks' "
          "complete messages), "
          f"its seeking reader {seek_salvaged}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
