#!/usr/bin/env python3
"""Inspect and repair rosbag2 MCAP bags without a ROS install.

  bag_tool.py info BAG                     files, size, duration, start/end, counts per topic
  bag_tool.py reindex BAG                  rebuild BAG/metadata.yaml from its .mcap files
  bag_tool.py recover SRC --out NEW_BAG    salvage every complete message of a bag or lone
                                           .mcap cut off by a crash into a new valid bag

Exit status: 0 on success, 2 on bad input (one message on stderr).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

try:
    from epw_msgs_py.storage.reader import open_bag
except ImportError:  # run from a checkout without the package installed
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from epw_msgs_py.storage.reader import open_bag

from epw_msgs_py.errors import BagError
from epw_msgs_py.storage.tools import format_info, recover, reindex


def _info(args: argparse.Namespace) -> int:
    with open_bag(args.bag, tolerant=args.tolerant) as bag:
        print(format_info(bag))
    return 0


def _reindex(args: argparse.Namespace) -> int:
    path = reindex(args.bag)
    with open_bag(args.bag) as bag:
        print(f"wrote {path}: {bag.message_count} messages on {len(bag.topics)} topics "
              f"in {len(bag.files)} file(s)")
    return 0


def _recover(args: argparse.Namespace) -> int:
    result = recover(args.source, args.out)
    for problem in result.problems:
        print(f"note: {problem}")
    print(f"recovered {result.messages} messages on {result.topics} topics into {result.out}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    parser = argparse.ArgumentParser(prog="bag_tool.py", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("info", help="summarize a bag like `ros2 bag info`")
    p.add_argument("bag", help="bag folder or .mcap file")
    p.add_argument("--tolerant", action="store_true",
                   help="report what is readable of a truncated or damaged bag")
    p.set_defaults(func=_info)
    p = sub.add_parser("reindex", help="rebuild metadata.yaml from the bag's .mcap files")
    p.add_argument("bag", help="bag folder")
    p.set_defaults(func=_reindex)
    p = sub.add_parser("recover", help="salvage a crashed bag or .mcap into a new bag")
    p.add_argument("source", help="bag folder or .mcap file (may be truncated)")
    p.add_argument("--out", required=True, help="new bag folder to create")
    p.set_defaults(func=_recover)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except BagError as err:
        print(f"bag_tool.py {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
