"""Recorder: every contract topic, ``/epw/plant/stats`` and ``/diagnostics`` into a rosbag2
MCAP bag.

    python -m epw_recorder [--ros-args -p out:=DIR -p compression:=zstd|lz4|none
                                  -p topics:=/clock,/epw/wheel_states ...]

Subscriptions are serialized (``raw=True``): the CDR bytes go to the bag untouched, whatever
they hold.  Log time = receive time, as rosbag2 records: with ``use_sim_time`` (as in the SIL,
like ``ros2 bag record --use-sim-time``) the recorder's simulated clock, i.e. the latest
plausible ``/clock`` (:class:`ReceiveClock`: never back, never more than ``max_clock_jump``
ahead); otherwise the system clock.  Header stamps are not log times: in a lockstep SIL a
sample is received around the ``/clock`` of its own or the previous sample, so align samples
by header stamp.  Stamps are audited (:class:`StampAudit`): a message too short for a header,
with a bad encapsulation or nanoseconds, a negative stamp, or a stamp further than
``stamp_tolerance`` from the receive time is still recorded and counted per topic as an
anomaly; so are rejected ``/clock`` values.  An exception in a callback is caught, counted and
logged (throttled); the recorder never dies of a message.  Health on ``/diagnostics`` (OK, or
WARN once anomalies or callback errors were counted).  QoS per topic from the contract.

On SIGINT or SIGTERM it takes what is still queued (until no message came for ``drain_quiet``
s), writes its counters into the bag as the MCAP metadata record ``epw_recorder``, finishes
the bag (summary, footer, metadata.yaml) and logs the message and anomaly counts per topic.
Exit code 0, or 2 for a bad parameter / existing folder.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from epw_bag.errors import BagError
from epw_bag.writer import Rosbag2Writer
from epw_core.validate import integer
from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_msgs_py.auth import KEY_ENV, CommandAuth
from epw_msgs_py.codec import NS
from epw_msgs_py.errors import ContractError
from epw_nodekit.nodebase import OK, WARN, Report, SilNode, run_node
from epw_nodekit.params import Spec, StartupError, affinity_spec, declare, idle_spec

HEADERLESS = {"std_msgs/msg/Float64", "visualization_msgs/msg/MarkerArray"}  # (stamps per marker)
METADATA_NAME = "epw_recorder"
"""Name of the MCAP metadata record with the recorder's counters."""
FOREIGN_CLOCK = {c.DIAGNOSTICS, c.STEERING_ANGLE, c.CMD_VEL}
"""Topics whose stamps may come from another clock (a node's wall clock, an operator
front-end's signed stamp): not compared with the receive time (malformed and negative stamps
still count)."""
PROGRESS_EVERY = 20  # samples between two progress messages (the plant's flow control)

# anomaly kinds
MALFORMED = "malformed"  # too short for a header, unknown encapsulation, nanosec >= 1e9
NEGATIVE = "negative_stamp"
ABSURD = "absurd_stamp"  # |stamp - receive time| > stamp_tolerance
CLOCK_BACK = "clock_backward"  # a /clock before the recorder's clock: ignored
CLOCK_JUMP = "clock_jump"  # a /clock more than max_clock_jump ahead: ignored
KINDS = (MALFORMED, NEGATIVE, ABSURD, CLOCK_BACK, CLOCK_JUMP)

def read_stamp(data: bytes) -> int | None:
    """Header stamp (ns) of CDR bytes of a stamped type or a rosgraph_msgs/Clock (the
    builtin_interfaces/Time right after the 4-byte encapsulation header); None if the bytes
    are too short, not plain CDR (big or little endian) or the nanoseconds are >= 1e9."""
    try:
        sec, nsec = codec.stamp_parts(data)
    except codec.CdrError:
        return None
    if nsec >= NS:
        return None
    return sec * NS + nsec


class ReceiveClock:
    """The recorder's simulated receive time: the latest ``/clock`` it accepted.

    It starts unset at 0; the first well-formed, non-negative ``/clock`` sets it, later ones
    move it forward by at most ``max_jump_ns``.  A ``/clock`` that is malformed, negative,
    earlier than the clock or too far ahead leaves it alone (the caller counts the kind)."""

    def __init__(self, max_jump_ns: int) -> None:
        self.max_jump_ns = integer("max_jump_ns", max_jump_ns, lo=1)
        self.now_ns = 0
        self.valid = False

    def now(self) -> int:
        """Receive time of a message arriving now (ns, never decreasing)."""
        return self.now_ns

    def advance(self, stamp_ns: int | None) -> str | None:
        """Take a ``/clock`` value (None: unreadable); the anomaly kind, or None if taken."""
        if stamp_ns is None:
            return MALFORMED
        if stamp_ns < 0:
            return NEGATIVE
        if self.valid:
            if stamp_ns < self.now_ns:
                return CLOCK_BACK
            if stamp_ns - self.now_ns > self.max_jump_ns:
                return CLOCK_JUMP
        self.now_ns = stamp_ns
        self.valid = True
        return None


class SystemClock:
    """Receive time without ``use_sim_time``: the system clock (ns since the epoch), never
    decreasing (a clock stepped back holds the last value)."""

    valid = True

    def __init__(self, source: Callable[[], int] = time.time_ns) -> None:
        self.source = source
        self.now_ns = 0

    def now(self) -> int:
        t = self.source()
        if t > self.now_ns:
            self.now_ns = t
        return self.now_ns


class StampAudit:
    """Counts stamp anomalies and callback errors per topic; decides what a stamp is."""

    def __init__(self, tolerance_ns: int) -> None:
        self.tolerance_ns = integer("tolerance_ns", tolerance_ns, lo=1)
        self.anomalies: dict[str, dict[str, int]] = {}
        self.errors: dict[str, int] = {}
        self.first_error: dict[str, str] = {}

    def problem(self, data: bytes, receive_ns: int, compare: bool = True) -> str | None:
        """The anomaly kind of a stamped message received at ``receive_ns``, or None.
        ``compare``: also check the stamp against the receive time."""
        t = read_stamp(data)
        if t is None:
            return MALFORMED
        if t < 0:
            return NEGATIVE
        if compare and abs(t - receive_ns) > self.tolerance_ns:
            return ABSURD
        return None

    def count(self, topic: str, kind: str) -> None:
        per = self.anomalies.setdefault(topic, {})
        per[kind] = per.get(kind, 0) + 1

    def error(self, topic: str, err: BaseException) -> None:
        self.errors[topic] = self.errors.get(topic, 0) + 1
        self.first_error.setdefault(topic, f"{type(err).__name__}: {err}")

    @property
    def total_anomalies(self) -> int:
        return sum(sum(k.values()) for k in self.anomalies.values())

    @property
    def total_errors(self) -> int:
        return sum(self.errors.values())

    def summary(self) -> str:
        """One line: ``topic kind n, ...`` of the anomalies and errors ('none' if none)."""
        parts = [f"{t} {k} {n}" for t, per in self.anomalies.items() for k, n in per.items()]
        parts += [f"{t} callback_errors {n} ({self.first_error[t]})"
                  for t, n in self.errors.items()]
        return ", ".join(parts) or "none"


def recorder_metadata(audit: StampAudit, counts: dict[str, int], clock: str,
                      max_jump_s: float, tolerance_s: float) -> dict[str, str]:
    """The ``epw_recorder`` metadata record (MCAP metadata values are strings; the maps
    are JSON)."""
    return {
        "receive_time": clock,
        "max_clock_jump_s": repr(max_jump_s),
        "stamp_tolerance_s": repr(tolerance_s),
        "messages": str(sum(counts.values())),
        "anomalies": str(audit.total_anomalies),
        "callback_errors": str(audit.total_errors),
        "anomalies_by_topic": json.dumps(audit.anomalies, sort_keys=True),
        "callback_errors_by_topic": json.dumps(audit.errors, sort_keys=True),
        "first_callback_error": json.dumps(audit.first_error, sort_keys=True),
    }


def all_topics() -> dict[str, c.TopicSpec]:
    """What is recorded by default: the contract's topics, the plant's stats, diagnostics and
    the 3D scene."""
    return {**c.TOPICS, c.PLANT_STATS: c.topic(c.PLANT_STATS),
            c.DIAGNOSTICS: c.AUXILIARY_TOPICS[c.DIAGNOSTICS], **c.SCENE_TOPICS}


def own_specs() -> list[Spec]:
    return [
        Spec("out", "", "", "bag folder to create (must not exist); empty = "
             "bags/sil_<date>_<time>"),
        Spec("topics", "", "", "comma-separated topics to record; empty = all contract topics, "
             "/epw/plant/stats, /diagnostics and the 3D scene"),
        Spec("compression", "zstd", "", "MCAP chunk compression", choices=("zstd", "lz4", "none")),
        Spec("drain_quiet", 0.3, "s", "on a signal, stop once no message came for this long",
             0.01, 60.0),
        Spec("max_clock_jump", 1.0, "s", "with use_sim_time, a /clock further ahead of the "
             "recorder's clock than this is recorded as an anomaly and does not move it (the "
             "plant's clock steps one sample at a time; a forged jump must not defeat the "
             "plant's flow control, which follows the recorder's clock)", 1e-6, 1e9),
        Spec("stamp_tolerance", 60.0, "s", "a header stamp further than this from the receive "
             "time is counted as an anomaly (the message is still recorded)", 1e-6, 1e9),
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
        self.max_clock_jump = values["max_clock_jump"]
        self.stamp_tolerance = values["stamp_tolerance"]
        self.sim_time = bool(self.get_parameter("use_sim_time").value)
        self.clock: ReceiveClock | SystemClock = (
            ReceiveClock(round(self.max_clock_jump * NS)) if self.sim_time else SystemClock())
        self.audit = StampAudit(round(self.stamp_tolerance * NS))
        try:
            self.writer = Rosbag2Writer(Path(out), compression=values["compression"])
            for name in names:
                spec = known[name]
                self.writer.add_topic(name, spec.type_name, spec.qos)
        except BagError as err:
            raise StartupError(f"parameter out={out!r}: {err}") from err
        self.path = self.writer.path
        prog = c.topic(c.RECORDER_PROGRESS)
        publish = self.create_publisher(prog.msg_class, prog.name, prog.qos).publish
        try:
            auth = CommandAuth.from_env()
        except ContractError as err:
            raise StartupError(f"environment {err}") from err
        self._progress = lambda t: publish(codec.progress(t, auth))  # (tagged with a key)
        if auth is None:
            self.get_logger().warning(f"{KEY_ENV} is not set: its progress carries no tag "
                                      "(a plant with a key refuses it)")
        self.counts = dict.fromkeys(names, 0)
        subscribe = list(names)
        if self.sim_time and c.CLOCK not in names:
            subscribe.append(c.CLOCK)  # the receive time, not recorded
        for name in subscribe:
            spec = known[name]
            self.create_subscription(spec.msg_class, name, self._callback(name, spec),
                                     spec.qos, raw=True)
        self.start_diagnostics(self.report)
        self.get_logger().info(
            f"recording {len(names)} topics into {self.path} (log time = receive time, "
            f"{'/clock' if self.sim_time else 'system clock'})")

    # --- health ----------------------------------------------------------------------------
    def report(self) -> Report:
        """/diagnostics: OK, or WARN once anomalies or callback errors were counted."""
        a = self.audit
        n_anom, n_err = a.total_anomalies, a.total_errors
        values: dict[str, Any] = {
            "messages": sum(self.counts.values()), "anomalies": n_anom,
            "callback_errors": n_err, "receive_time_ns": self.clock.now_ns}
        for kind in KINDS:
            values[kind] = sum(per.get(kind, 0) for per in a.anomalies.values())
        if n_anom or n_err:
            return WARN, f"recording; {n_anom} stamp anomalies, {n_err} callback errors", values
        return OK, "recording", values

    def _anomaly(self, topic: str, kind: str, data: bytes, receive_ns: int) -> None:
        self.audit.count(topic, kind)
        stamp = read_stamp(data)
        what = f"{len(data)} bytes" if stamp is None else f"stamp {stamp} ns"
        self.warn(f"anomaly {topic} {kind}",
                  f"{topic}: {kind} ({what}, receive time {receive_ns} ns): recorded, counted")

    def _error(self, topic: str, err: BaseException) -> None:
        self.audit.error(topic, err)
        self.warn(f"error {topic}", f"{topic}: callback error {type(err).__name__}: {err} "
                  "(counted; the recorder goes on)")

    # --- callbacks -------------------------------------------------------------------------
    def _callback(self, name: str, spec: c.TopicSpec) -> Callable[[bytes], None]:
        write = self.writer.write
        counts = self.counts
        clock = self.clock
        now = clock.now
        problem = self.audit.problem
        anomaly, error = self._anomaly, self._error
        if name == c.CLOCK and isinstance(clock, ReceiveClock):
            every = PROGRESS_EVERY
            progress = self._progress
            set_sim_time = self.set_sim_time
            advance = clock.advance

            recorded = name in counts
            seen = [0]

            def on_clock(data: bytes) -> None:
                try:
                    kind = advance(read_stamp(data))
                    t = clock.now_ns
                    if recorded:
                        write(name, data, t, strict=False)
                        counts[name] += 1
                    n = seen[0] = seen[0] + 1
                    if kind is not None:
                        anomaly(name, kind, data, t)
                    if n % every == 0:
                        progress(t)  # the latest clock written
                        set_sim_time(t)  # (the recorder's own clock needs no finer grain)
                except Exception as err:
                    error(name, err)
            return on_clock
        if name == c.CLOCK:  # system clock: /clock is data; progress = the latest one
            every = PROGRESS_EVERY
            progress = self._progress

            def on_clock_data(data: bytes) -> None:
                try:
                    t = now()
                    write(name, data, t, strict=False)
                    n = counts[name] = counts[name] + 1
                    kind = problem(data, t)
                    if kind is not None:
                        anomaly(name, kind, data, t)
                    if n % every == 0 and kind not in (MALFORMED, NEGATIVE):
                        progress(read_stamp(data) or 0)
                except Exception as err:
                    error(name, err)
            return on_clock_data
        if spec.type_name in HEADERLESS:
            def on_plain(data: bytes) -> None:
                try:
                    t = now()
                    write(name, data, t, strict=False)
                    counts[name] += 1
                    if len(data) < 12:  # (a Float64: 4 + 8 bytes)
                        anomaly(name, MALFORMED, data, t)
                except Exception as err:
                    error(name, err)
            return on_plain
        compare = name not in FOREIGN_CLOCK

        def on_stamped(data: bytes) -> None:
            try:
                t = now()
                write(name, data, t, strict=False)
                counts[name] += 1
                kind = problem(data, t, compare and clock.valid)
                if kind is not None:
                    anomaly(name, kind, data, t)
            except Exception as err:
                error(name, err)
        return on_stamped

    def finish(self, executor: Any) -> None:
        """Take what is still queued, write the counters, finish the bag."""
        try:
            self.publish_diagnostics()  # the last word on health (recorded by the drain)
        except Exception as err:  # (a context already shutting down)
            self.get_logger().warning(f"final /diagnostics not published: {err}")
        # quiet = no data; /diagnostics come from timers (ours too) as long as nodes live
        data = [t for t in self.counts if t != c.DIAGNOSTICS]
        quiet_until = time.monotonic() + self.drain_quiet
        last = -1
        while time.monotonic() < quiet_until:
            executor.spin_once(timeout_sec=0.02)
            total = sum(self.counts[t] for t in data)
            if total != last:
                last = total
                quiet_until = time.monotonic() + self.drain_quiet
        meta = recorder_metadata(self.audit, self.counts,
                                 "/clock (use_sim_time)" if self.sim_time else "system clock",
                                 self.max_clock_jump, self.stamp_tolerance)
        try:
            self.writer.add_metadata(METADATA_NAME, meta)
        except BagError as err:
            self.get_logger().error(f"recorder counters not written into the bag: {err}")
        self.writer.close()
        lines = ", ".join(f"{t} {n}" for t, n in self.counts.items() if n)
        self.get_logger().info(f"bag finished: {self.path} ({sum(self.counts.values())} "
                               f"messages: {lines})")
        log = self.get_logger().warning if self.audit.total_anomalies or \
            self.audit.total_errors else self.get_logger().info
        log(f"anomalies: {self.audit.summary()}")


def main(argv: list[str] | None = None) -> int:
    """``python -m epw_recorder [--ros-args ...]``; ``--help`` lists every parameter."""
    return run_node("epw_recorder", RecorderNode, argv, specs=own_specs, about=__doc__ or "",
                    scenario=False)


if __name__ == "__main__":
    import sys

    sys.exit(main())
