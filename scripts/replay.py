#!/usr/bin/env python3
"""Republish a bag's topics at their recorded timing (like ``ros2 bag play``).

    scripts/replay.py BAG [--rate R] [--clock [HZ]] [--topics T [T ...]]
                      [--remap OLD:=NEW ...] [--loop] [--start-offset S]
                      [--wait-subscribers S] [--delay S]

Publishes the recorded CDR bytes unchanged, with the contract's QoS for contract topics and
the bag's offered QoS for others.  ``--remap /epw/wheel_reference:=/other`` renames a topic,
e.g. to drive a fresh controller run with a recorded reference.  The domain is the usual
``ROS_DOMAIN_ID``; set ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` to stay on this machine.
Ctrl-C stops.  Exit status: 0 played, 2 bad arguments or unreadable bag, 4 --wait-subscribers
timed out (nothing played).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from epw_msgs_py.runtime.replay import Player, ReplayError, parse_remap  # noqa: E402
from epw_msgs_py.validate import non_negative  # noqa: E402

EXIT_OK, EXIT_USAGE, EXIT_NO_SUBSCRIBERS = 0, 2, 4


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bag", type=Path, help="rosbag2 folder or .mcap file")
    ap.add_argument("--rate", type=float, default=1.0, help="time scale (default 1.0)")
    ap.add_argument("--clock", type=float, nargs="?", const=40.0, default=None, metavar="HZ",
                    help="publish /clock from the bag's time at HZ of bag time (default 40); "
                         "the bag's own /clock is then not replayed")
    ap.add_argument("--topics", nargs="+", metavar="TOPIC", help="only these recorded topics")
    ap.add_argument("--remap", action="append", default=[], metavar="OLD:=NEW",
                    help="publish recorded topic OLD as NEW (repeatable)")
    ap.add_argument("--loop", action="store_true", help="start over at the end")
    ap.add_argument("--start-offset", type=float, default=0.0, metavar="S",
                    help="skip the first S seconds of the bag")
    ap.add_argument("--wait-subscribers", type=float, default=0.0, metavar="S",
                    help="wait up to S s until every topic has a subscriber (0: do not wait)")
    ap.add_argument("--delay", type=float, default=0.0, metavar="S",
                    help="sleep S s after creating the publishers (discovery)")
    ap.add_argument("--node-name", default="epw_replay")
    ap.add_argument("--quiet", action="store_true")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        non_negative("--delay", args.delay, unit="s", error=ReplayError)
        non_negative("--wait-subscribers", args.wait_subscribers, unit="s", error=ReplayError)
        player = Player(
            args.bag, rate=args.rate, topics=args.topics, remap=parse_remap(args.remap),
            loop=args.loop, start_offset=args.start_offset, clock_hz=args.clock,
        )
    except ReplayError as exc:
        print(f"replay.py: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    import rclpy
    from rclpy.node import Node

    stop = threading.Event()
    # args=[]: our OLD:=NEW options must not be read as (deprecated) ROS remap rules
    rclpy.init(args=[], signal_handler_options=rclpy.SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        with player:
            for p in player.problems:
                print(f"replay.py: warning: {p}", file=sys.stderr)
            node = Node(args.node_name)
            player.attach(node)
            if not args.quiet:
                for p in player.plans:
                    arrow = p.recorded if p.published == p.recorded else \
                        f"{p.recorded} -> {p.published}"
                    print(f"{arrow} ({p.type}, {p.messages} msgs, QoS from {p.qos_source})")
            if args.wait_subscribers and not player.wait_for_subscribers(args.wait_subscribers):
                print(f"replay.py: no subscriber on some topic after {args.wait_subscribers} s",
                      file=sys.stderr)
                return EXIT_NO_SUBSCRIBERS
            if args.delay:
                stop.wait(args.delay)
            stats = player.play(stop)
            node.destroy_node()
    except ReplayError as exc:
        print(f"replay.py: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    finally:
        rclpy.try_shutdown()
    if not args.quiet:
        print(f"published {stats.total} messages (+{stats.clock_messages} /clock) in "
              f"{stats.wall_s:.3f} s for {stats.bag_s:.3f} s of bag over {stats.loops} loop(s); "
              f"max lag {stats.max_lag_s * 1e3:.1f} ms" + (" (stopped)" if stats.stopped else ""))
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
