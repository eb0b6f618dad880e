"""Recorder: every contract topic (and ``/epw/plant/stats``) into a rosbag2 MCAP bag.

    python -m epw_msgs_py.record [--ros-args -p out:=DIR -p compression:=zstd|none
                                  -p topics:=/clock,/epw/wheel_states ...]

Subscriptions are serialized (``raw=True``): the CDR bytes go to the bag untouched.  Log time
= simulation time: the header stamp for stamped types (the builtin_interfaces/Time right after
the 4-byte encapsulation header, read with struct) and the time of a rosgraph_msgs/Clock; for
headerless types (``/epw/steering_angle``) the latest ``/clock``.  QoS per topic from the
contract (reliable, depth 1000).  On SIGINT or SIGTERM it takes what is still queued (until
no message came for ``drain_quiet`` s), finishes the bag (summary, footer, metadata.yaml) and
logs the message count per topic.  Exit code 0, or 2 for a bad parameter / existing folder.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from epw_msgs_py import contract as c
from epw_msgs_py import wire
from epw_msgs_py.bag import Rosbag2Writer
from epw_msgs_py.errors import BagError
from epw_msgs_py.nodekit import SilNode, run_node
from epw_msgs_py.rosparams import Spec, StartupError, affinity_spec, declare, idle_spec

HEADERLESS = {"std_msgs/msg/Float64"}


def all_topics() -> dict[str, c.TopicSpec]:
    """What is recorded by default: the contract's topics and the plant's stats."""
    return {**c.TOPICS, wire.PLANT_STATS: wire.PLANT_STATS_SPEC}


def own_specs() -> list[Spec]:
    return [
        Spec("out", "", "", "bag folder to create (must not exist); empty = "
             "bags/sil_<date>_<time>"),
        Spec("topics", "", "", "comma-separated topics to record; empty = all contract topics "
             "and /epw/plant/stats"),
        Spec("compression", "zstd", "", "MCAP chunk compression", choices=("zstd", "none")),
        Spec("drain_quiet", 0.3, "s", "on a signal, stop once no message came for this long",
             0.01, 60.0),
        idle_spec(),  # (a lockstep plant waits for its progress: nothing is lost)
        affinity_spec(),
    ]


class RecorderNode(SilNode):
    """See the module doc."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("epw_recorder", **kwargs)
        values = declare(self, own_specs())
        self.apply_scheduling(values)
        known = all_topics()
        names = [t.strip() for t in values["topics"].split(",") if t.strip()] or list(known)
        unknown = [t for t in names if t not in known]
        if unknown:
            raise StartupError(f"parameter topics: {unknown[0]!r} is not a contract topic "
                               f"(known: {', '.join(sorted(known))})")
        out = values["out"] or f"bags/sil_{time.strftime('%Y_%m_%d-%H_%M_%S')}"
        self.drain_quiet = values["drain_quiet"]
        try:
            self.writer = Rosbag2Writer(Path(out), compression=values["compression"])
            for name in names:
                spec = known[name]
                self.writer.add_topic(name, spec.type_name, spec.qos)
        except BagError as err:
            raise StartupError(f"parameter out={out!r}: {err}") from err
        self.path = self.writer.path
        prog = wire.RECORDER_PROGRESS_SPEC
        self._progress = self.create_publisher(prog.msg_class, prog.name, prog.qos).publish
        self.counts = dict.fromkeys(names, 0)
        self.clock_ns = 0
        self.received = 0
        for name in names:
            spec = known[name]
            self.create_subscription(spec.msg_class, name, self._callback(name, spec),
                                     spec.qos, raw=True)
        self.get_logger().info(f"recording {len(names)} topics into {self.path}")

    def _callback(self, name: str, spec: c.TopicSpec) -> Any:
        write = self.writer.write
        counts = self.counts
        stamp = wire.stamp_ns_of
        if name == c.CLOCK:
            every = wire.RECORDER_PROGRESS_EVERY
            progress = self._progress

            set_sim_time = self.set_sim_time

            def on_clock(data: bytes) -> None:
                t = self.clock_ns = stamp(data)
                write(name, data, t)
                n = counts[name] = counts[name] + 1
                if n % every == 0:
                    progress(data)
                    set_sim_time(t)  # (the recorder's own clock needs no finer grain)
            return on_clock
        if spec.type_name in HEADERLESS:
            def on_plain(data: bytes) -> None:
                write(name, data, self.clock_ns)
                counts[name] += 1
            return on_plain

        def on_stamped(data: bytes) -> None:
            try:
                t = stamp(data)
            except Exception:  # shorter than a header: keep it, at the latest clock
                t = self.clock_ns
            write(name, data, t)
            counts[name] += 1
        return on_stamped

    def finish(self, executor: Any) -> None:
        """Take what is still queued, then finish the bag."""
        quiet_until = time.monotonic() + self.drain_quiet
        last = -1
        while time.monotonic() < quiet_until:
            executor.spin_once(timeout_sec=0.02)
            total = sum(self.counts.values())
            if total != last:
                last = total
                quiet_until = time.monotonic() + self.drain_quiet
        self.writer.close()
        lines = ", ".join(f"{t} {n}" for t, n in self.counts.items() if n)
        self.get_logger().info(f"bag finished: {self.path} ({sum(self.counts.values())} "
                               f"messages: {lines})")


def main(argv: list[str] | None = None) -> int:
    """``python -m epw_msgs_py.record [--ros-args ...]``."""
    return run_node("epw_recorder", RecorderNode, argv)


if __name__ == "__main__":
    import sys

    sys.exit(main())
