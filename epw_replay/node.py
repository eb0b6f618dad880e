"""Republish a bag's messages at their recorded timing (like ``ros2 bag play``).

:class:`Player` reads a bag through :mod:`epw_bag.reader` (tolerantly: a truncated
file plays up to its cut) and publishes each message's recorded CDR bytes unchanged
(``Publisher.publish(bytes)`` is rclpy's raw publish) on its topic, optionally renamed
(``remap``), at ``t_wall = t_start + (log_time - first_log_time - start_offset) / rate``.
QoS: the contract's for contract topics (by the recorded name), else the bag's first
offered profile, else depth 10 reliable volatile.  With ``clock_hz`` it also publishes
``/clock`` with the bag's time (log time) at that rate of bag time, and the bag's own
``/clock`` is not replayed.

Before the first message :meth:`Player.wait_for_matches` holds the publishers until each has
matched every subscription the graph shows for its topic (and at least ``--wait-for-subscribers
N``), watching the graph for a discovery window first; the decision is
:class:`~epw_replay.match_gate.MatchGate`'s.  At the end the player waits until
reliable subscribers acknowledged everything (:meth:`Player.drain`).

While it plays, every ``ack_every`` messages of a topic that a reliable subscription has
matched, it waits (at most ``ack_timeout`` s) until that subscription acknowledged them, and
shifts its schedule by the wait: for reliable subscribers ``rate`` is a maximum, and a slow one
loses nothing to the writer's history (the rule: :mod:`epw_replay.ack_pace`); how long it
waited is in :class:`PlayStats` and in the command's last lines.

The player never spins the node: it only publishes, so it can share a node whose executor
runs elsewhere.  Isolate test runs with ``ROS_DOMAIN_ID`` and
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``.

The command (:func:`main`; ``--help`` for the options):

    epw-replay BAG [--rate R] [--clock [HZ]] [--topics T [T ...]] [--remap OLD:=NEW ...]
               [--loop] [--start-offset S] [--wait-for-subscribers N] [--match-timeout S]
               [--discovery S] [-d/--delay S] [--ack-every N] [--ack-timeout S]

Exit status: 0 played, 2 bad arguments or unreadable bag, 4 fewer than
``--wait-for-subscribers`` subscribers matched within ``--match-timeout`` (nothing played).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rclpy.qos import QoSProfile

from epw_bag.errors import BagError
from epw_bag.opener import open_bag
from epw_bag.reader import Bag
from epw_core.validate import (
    non_negative,  # noqa: E402
    positive,
)
from epw_msgs_py import contract as c
from epw_msgs_py.convert import message_class
from epw_msgs_py.errors import DefinitionError
from epw_replay.ack_pace import AckPacer, PaceError, fast_heartbeats
from epw_replay.match_gate import GateError, GateResult, MatchGate
from epw_replay.plan import ReplayError, TopicPlan, parse_remap, qos_for

__all__ = ["ReplayError", "Player", "PlayStats", "parse_remap", "TopicPlan", "main"]

NS_PER_S = 1_000_000_000


@dataclass
class PlayStats:
    """What one :meth:`Player.play` did."""

    published: dict[str, int] = field(default_factory=dict)
    """Messages published per *published* topic name."""
    clock_messages: int = 0
    loops: int = 0
    wall_s: float = 0.0
    bag_s: float = 0.0
    max_lag_s: float = 0.0
    """Largest delay behind the schedule at a publish (s): the player could not keep up."""
    stopped: bool = False
    pacer: AckPacer | None = None
    """The waits for reliable subscribers' acknowledgements (per topic)."""

    @property
    def total(self) -> int:
        return sum(self.published.values())

    @property
    def ack_wait_s(self) -> float:
        """Wall seconds spent waiting for reliable subscribers (the schedule shifted by it)."""
        return self.pacer.waited_s if self.pacer is not None else 0.0


class Player:
    """Replays the bag at ``path``; see the module doc.

    ``rate`` (> 0) scales time (2.0 = twice as fast); ``topics``: recorded names to play
    (default all); ``remap``: recorded name -> published name; ``loop``: start over at the
    end until stopped; ``start_offset`` (s): skip that much of the bag's beginning;
    ``clock_hz``: publish ``/clock`` at this rate of bag time (None: no clock);
    ``ack_every``: wait for reliable subscribers every that many messages of a topic (None:
    half the writer's depth, at most 500; 0: never); ``ack_timeout`` (s): one wait's bound.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        rate: float = 1.0,
        topics: Sequence[str] | None = None,
        remap: Mapping[str, str] | None = None,
        loop: bool = False,
        start_offset: float = 0.0,
        clock_hz: float | None = None,
        ack_every: int | None = None,
        ack_timeout: float = 10.0,
    ) -> None:
        self.rate = positive("rate", rate, error=ReplayError)
        self.ack_every = ack_every
        self.ack_timeout = ack_timeout
        self.start_offset = non_negative("start_offset", start_offset, unit="s",
                                         error=ReplayError)
        if clock_hz is not None:
            positive("clock_hz", clock_hz, unit="Hz, or None for no /clock", error=ReplayError)
        self.path = Path(path)
        self.loop = loop
        self.clock_hz = clock_hz
        try:
            self.bag: Bag = open_bag(self.path, tolerant=True)
        except BagError as err:
            raise ReplayError(f"cannot replay {self.path}: {err}") from err
        try:
            self.plans = self._plan(topics, dict(remap or {}))
        except BaseException:
            self.bag.close()
            raise
        try:
            self._new_pacer()  # (the options checked before anything is played)
        except PaceError as err:
            self.bag.close()
            raise ReplayError(str(err)) from err
        self.problems = list(self.bag.problems)
        self._pubs: dict[str, Any] = {}
        self._clock_pub: Any = None
        self._node: Any = None
        self._attached_at = 0.0

    # -- planning
    def _plan(self, topics: Sequence[str] | None, remap: dict[str, str]) -> list[TopicPlan]:
        have = self.bag.topics
        names = list(have) if topics is None else list(dict.fromkeys(topics))
        unknown = [n for n in names if n not in have]
        if unknown:
            raise ReplayError(f"--topics {unknown}: not in {self.path} (it has "
                              f"{sorted(have)})")
        bad = [o for o in remap if o not in have]
        if bad:
            raise ReplayError(f"--remap of {bad}: no such topic in {self.path} "
                              f"(it has {sorted(have)})")
        if self.clock_hz is not None and c.CLOCK in names:
            names.remove(c.CLOCK)  # the player's own /clock replaces the recorded one
        plans: list[TopicPlan] = []
        by_target: dict[str, str] = {}
        for name in names:
            info = have[name]
            if info.serialization_format != "cdr":
                raise ReplayError(f"topic {name}: serialization {info.serialization_format!r}"
                                  " cannot be published by rclpy (only cdr)")
            target = remap.get(name, name)
            if target in by_target and have[by_target[target]].type != info.type:
                raise ReplayError(f"--remap: {name} ({info.type}) and {by_target[target]} "
                                  f"({have[by_target[target]].type}) would share {target}")
            by_target[target] = name
            qos, src = qos_for(name, info)
            plans.append(TopicPlan(name, target, info.type, qos, src, info.message_count))
        if self.clock_hz is not None and c.CLOCK in by_target:
            raise ReplayError(f"--clock: {by_target[c.CLOCK]} is remapped onto {c.CLOCK}; "
                              "drop --clock or that remap")
        return plans

    # -- ROS
    def attach(self, node: Any) -> None:
        """Create the publishers on ``node`` (an rclpy Node)."""
        self._node = node
        self._attached_at = time.monotonic()
        for plan in self.plans:
            try:
                cls = message_class(plan.type)
            except DefinitionError as err:
                raise ReplayError(f"topic {plan.recorded}: cannot publish {plan.type} "
                                  f"(its Python package is not installed: {err})") from err
            if plan.published not in self._pubs:
                self._pubs[plan.published] = node.create_publisher(cls, plan.published,
                                                                   plan.qos)
        if self.clock_hz is not None:
            from rosgraph_msgs.msg import Clock

            self._clock_pub = node.create_publisher(Clock, c.CLOCK, c.topic(c.CLOCK).qos)

    def wait_for_subscribers(self, timeout: float, topics: Iterable[str] | None = None) -> bool:
        """Wait up to ``timeout`` s until every publisher (or those of the published names
        ``topics``) has at least one subscriber; returns whether they all do."""
        pubs = [self._pubs[t] for t in (topics if topics is not None else self._pubs)]
        deadline = time.monotonic() + timeout
        while True:
            if all(p.get_subscription_count() > 0 for p in pubs):
                return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.01)

    def _endpoints(self) -> list[tuple[str, Any, QoSProfile, str]]:
        """(published name, publisher, its QoS, type) of every publisher, /clock included."""
        out = []
        seen: set[str] = set()
        for p in self.plans:
            if p.published not in seen:
                seen.add(p.published)
                out.append((p.published, self._pubs[p.published], p.qos, p.type))
        if self._clock_pub is not None:
            out.append((c.CLOCK, self._clock_pub, c.topic(c.CLOCK).qos,
                        c.topic(c.CLOCK).type_name))
        return out

    def _offered_qos(self, topic: str, fallback: QoSProfile) -> QoSProfile:
        """Our publisher's QoS as the graph shows it (rmw's actual values: a default
        deadline reads ``Infinite`` there, 0 in the requested profile, and rclpy's
        compatibility check would call the two incompatible); ``fallback`` if not found."""
        name, ns = self._node.get_name(), self._node.get_namespace()
        for info in self._node.get_publishers_info_by_topic(topic):
            if info.node_name == name and info.node_namespace == ns:
                return info.qos_profile
        return fallback

    def _graph_counts(self, topic: str, qos: QoSProfile, type_name: str) -> tuple[int, int]:
        """Subscriptions of ``topic`` in the graph that can match a publisher of ``type_name``
        with ``qos``, and those that cannot (other type, incompatible QoS)."""
        from rclpy.qos import QoSCompatibility, qos_check_compatible

        ok = bad = 0
        for info in self._node.get_subscriptions_info_by_topic(topic):
            compatible = qos_check_compatible(qos, info.qos_profile)[0]
            if info.topic_type == type_name and compatible != QoSCompatibility.ERROR:
                ok += 1
            else:
                bad += 1
        return ok, bad

    def wait_for_matches(self, *, min_subscribers: int = 0, timeout: float = 10.0,
                         discovery: float = 3.0, stop: threading.Event | None = None,
                         poll: float = 0.01) -> GateResult:
        """Hold until every publisher matched the subscriptions the graph shows for its
        topic and at least ``min_subscribers``, the graph watched ``discovery`` s since
        :meth:`attach`; gives up after ``timeout`` s (see :mod:`.match_gate`)."""
        if self._node is None:
            raise ReplayError("attach(node) must be called before wait_for_matches()")
        eps = [(t, pub, self._offered_qos(t, qos), ty) for t, pub, qos, ty in self._endpoints()]
        gate = MatchGate([e[0] for e in eps], min_subscribers=min_subscribers,
                         timeout=timeout, discovery=discovery)
        stop = stop or threading.Event()
        while True:
            now = time.monotonic() - self._attached_at
            for topic, pub, qos, type_name in eps:
                ok, bad = self._graph_counts(topic, qos, type_name)
                gate.observe(topic, now, pub.get_subscription_count(), ok, bad)
            result = gate.decide(now)
            if result is not None:
                return result
            if stop.is_set():
                return gate.result(now)
            stop.wait(poll)

    def _new_pacer(self) -> AckPacer:
        depths = {p.published: int(p.qos.depth) for p in self.plans}
        if self.clock_hz is not None:
            depths[c.CLOCK] = c.topic(c.CLOCK).depth
        return AckPacer(depths, every=self.ack_every, timeout=self.ack_timeout)

    def _reliable_reader(self, topic: str, pub: Any) -> bool:
        """Whether a reliable subscription of ``topic`` is matched to ``pub`` now."""
        from rclpy.qos import ReliabilityPolicy

        if pub.get_subscription_count() == 0:
            return False
        return any(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                   for i in self._node.get_subscriptions_info_by_topic(topic))

    def _hold(self, pacer: AckPacer, topic: str, pub: Any, stop: threading.Event) -> float:
        """Wait until ``pub``'s reliable subscribers acknowledged everything (at most
        ``ack_timeout`` s, in slices so ``stop`` is heard); the seconds waited."""
        from rclpy.duration import Duration

        if not self._reliable_reader(topic, pub):
            return 0.0
        t = time.monotonic()
        end = t + pacer.timeout
        acked = False
        while not acked and not stop.is_set():
            left = end - time.monotonic()
            if left <= 0:
                break
            acked = pub.wait_for_all_acked(Duration(nanoseconds=round(min(left, 0.1) * 1e9)))
        waited = time.monotonic() - t
        pacer.waited(topic, waited, acked or stop.is_set())
        return waited

    def _publish_clock(self, t_ns: int) -> None:
        from builtin_interfaces.msg import Time
        from rosgraph_msgs.msg import Clock

        self._clock_pub.publish(Clock(clock=Time(sec=t_ns // NS_PER_S,
                                                 nanosec=t_ns % NS_PER_S)))

    def play(self, stop: threading.Event | None = None, delay: float = 0.0) -> PlayStats:
        """Publish the planned topics at their recorded timing until the end (or forever
        with ``loop``) or until ``stop`` is set, sleeping ``delay`` wall seconds before each
        loop (as ``ros2 bag play --delay``); call :meth:`attach` first."""
        if not self._pubs and self.plans:
            raise ReplayError("attach(node) must be called before play()")
        stop = stop or threading.Event()
        stats = PlayStats(published={p.published: 0 for p in self.plans})
        stats.pacer = pacer = self._new_pacer()
        route = {p.recorded: (self._pubs[p.published], p.published) for p in self.plans}
        start = self.bag.start_ns
        t_wall0 = time.monotonic()
        if start is None or not route and self.clock_hz is None:
            stats.wall_s = time.monotonic() - t_wall0
            return stats
        first = start + round(self.start_offset * NS_PER_S)
        clock_step = round(NS_PER_S / self.clock_hz) if self.clock_hz else 0
        while not stop.is_set():
            if delay and not self._wait(stop, time.monotonic() + delay):
                stats.stopped = True
                break
            t0 = time.monotonic()
            next_clock = first
            last = first
            for topic, lt, data in self.bag.messages(list(route), start_ns=first):
                due = t0 + (lt - first) / NS_PER_S / self.rate
                if clock_step:
                    while next_clock <= lt:
                        self._wait(stop, t0 + (next_clock - first) / NS_PER_S / self.rate)
                        self._publish_clock(next_clock)
                        stats.clock_messages += 1
                        next_clock += clock_step
                        if pacer.published(c.CLOCK):
                            t0 += self._hold(pacer, c.CLOCK, self._clock_pub, stop)
                if not self._wait(stop, due):
                    stats.stopped = True
                    break
                lag = time.monotonic() - due
                if lag > stats.max_lag_s:
                    stats.max_lag_s = lag
                pub, name = route[topic]
                pub.publish(data)
                stats.published[name] += 1
                last = lt
                if pacer.published(name):  # (the schedule shifted by the wait)
                    t0 += self._hold(pacer, name, pub, stop)
            stats.loops += 1
            stats.bag_s += (last - first) / NS_PER_S
            if stats.stopped or not self.loop:
                break
        self.drain()
        stats.wall_s = time.monotonic() - t_wall0
        return stats

    def drain(self, timeout: float = 5.0) -> bool:
        """Wait up to ``timeout`` s until every reliable subscriber acknowledged what was
        published (so a replay that ends right away loses nothing); False on timeout."""
        from rclpy.duration import Duration

        pubs = [*self._pubs.values(), *([self._clock_pub] if self._clock_pub else [])]
        ok = True
        for pub in pubs:
            ok = pub.wait_for_all_acked(Duration(nanoseconds=round(timeout * 1e9))) and ok
        return ok

    @staticmethod
    def _wait(stop: threading.Event, until: float) -> bool:
        """Sleep until the monotonic time ``until``; False if ``stop`` was set."""
        while True:
            if stop.is_set():
                return False
            left = until - time.monotonic()
            if left <= 0:
                return True
            stop.wait(min(left, 0.05))

    def close(self) -> None:
        self.bag.close()

    def __enter__(self) -> Player:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --- the epw-replay command ---------------------------------------------------------
EXIT_OK, EXIT_USAGE, EXIT_NO_SUBSCRIBERS = 0, 2, 4
PROG = "epw-replay"


class _Parser(argparse.ArgumentParser):
    """argparse whose errors are one line (and exit 2), not usage + error."""

    def error(self, message: str) -> Any:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{PROG}: error: {message} (--help lists the options)\n")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = _Parser(
        prog=PROG,
        description="Republish a bag's topics at their recorded timing (like ros2 bag play).")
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
    ap.add_argument("--wait-for-subscribers", type=int, default=0, metavar="N",
                    help="before the first message, also wait until every publisher has at "
                         "least N matched subscriptions (default 0); fewer after "
                         "--match-timeout: exit 4, nothing played")
    ap.add_argument("--match-timeout", type=float, default=10.0, metavar="S",
                    help="wait at most S s before the first message for every publisher to "
                         "match the subscriptions the ROS graph shows for its topic (default "
                         "10; 0: publish at once, a subscriber not yet matched loses the "
                         "first messages)")
    ap.add_argument("--discovery", type=float, default=3.0, metavar="S",
                    help="watch the graph at least S s before trusting it (default 3, Fast "
                         "DDS's announcement period: a running participant that missed ours "
                         "is heard from within it); 0 with --wait-for-subscribers N starts "
                         "as soon as N matched")
    ap.add_argument("-d", "--delay", type=float, default=0.0, metavar="S",
                    help="sleep S wall seconds after the publishers are ready, before play "
                         "(each loop), as ros2 bag play --delay")
    ap.add_argument("--wait-subscribers", type=float, default=None, metavar="S",
                    help="deprecated: the same as --wait-for-subscribers 1 --match-timeout S")
    ap.add_argument("--ack-every", type=int, default=None, metavar="N",
                    help="for a topic with a reliable subscriber, wait for its "
                         "acknowledgements every N messages (default: half the writer's "
                         "depth, at most 500; must be below the depth; 0: never wait, a slow "
                         "subscriber loses what the writer's history overwrites)")
    ap.add_argument("--ack-timeout", type=float, default=10.0, metavar="S",
                    help="one wait's bound (default 10 s); a subscriber that does not "
                         "acknowledge within it ends the waits on that topic (reported)")
    ap.add_argument("--node-name", default="epw_replay")
    ap.add_argument("--quiet", action="store_true",
                    help="print only warnings and errors")
    return ap.parse_args(argv)


def _check_options(args: argparse.Namespace) -> None:
    """Bad option values -> ReplayError naming the option (before the bag is opened)."""
    if args.wait_subscribers is not None:
        non_negative("--wait-subscribers", args.wait_subscribers, unit="s", error=ReplayError)
        print(f"{PROG}: warning: --wait-subscribers is deprecated: use --wait-for-subscribers "
              f"1 --match-timeout {args.wait_subscribers:g}", file=sys.stderr)
        if args.wait_subscribers > 0:
            args.wait_for_subscribers = max(args.wait_for_subscribers, 1)
            args.match_timeout = args.wait_subscribers
    try:
        MatchGate([], min_subscribers=args.wait_for_subscribers, timeout=args.match_timeout,
                  discovery=args.discovery)
    except GateError as err:
        raise ReplayError(str(err)) from err
    non_negative("--delay", args.delay, unit="s", error=ReplayError)


def _report(result: GateResult, quiet: bool) -> bool:
    """Print the gate's outcome; False when --wait-for-subscribers was not met."""
    short = result.short_of_minimum
    for t in result.topics:
        if t in short:
            print(f"{PROG}: error: {t.describe()}", file=sys.stderr)
        elif not t.satisfied:
            print(f"{PROG}: warning: {t.describe()}: its first messages may be lost",
                  file=sys.stderr)
        elif not quiet:
            print(t.describe())
    if short:
        print(f"{PROG}: error: fewer than --wait-for-subscribers "
              f"{short[0].min_subscribers} matched on {len(short)} topic(s) after "
              f"{result.waited_s:.3f} s; nothing played", file=sys.stderr)
        return False
    if not quiet:
        state = "ready" if result.opened else "not all matched"
        print(f"publishers {state} after {result.waited_s:.3f} s")
    return True


def main(argv: list[str] | None = None) -> int:
    """``epw-replay BAG [options]`` (see the module doc); the exit status."""
    args = parse_args(argv)
    try:
        _check_options(args)
        player = Player(
            args.bag, rate=args.rate, topics=args.topics, remap=parse_remap(args.remap),
            loop=args.loop, start_offset=args.start_offset, clock_hz=args.clock,
            ack_every=args.ack_every, ack_timeout=args.ack_timeout,
        )
    except ReplayError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    import rclpy
    from rclpy.node import Node

    stop = threading.Event()
    profile = fast_heartbeats() if args.ack_every != 0 else None
    # args=[]: our OLD:=NEW options must not be read as (deprecated) ROS remap rules
    rclpy.init(args=[], signal_handler_options=rclpy.SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        with player:
            for problem in player.problems:
                print(f"{PROG}: warning: {problem}", file=sys.stderr)
            node = Node(args.node_name)
            if profile is not None:
                profile.unlink()  # (read when the first node made the DDS participant)
                profile = None
            player.attach(node)
            if not args.quiet:
                for p in player.plans:
                    arrow = p.recorded if p.published == p.recorded else \
                        f"{p.recorded} -> {p.published}"
                    print(f"{arrow} ({p.type}, {p.messages} msgs, QoS from {p.qos_source})")
            result = player.wait_for_matches(
                min_subscribers=args.wait_for_subscribers, timeout=args.match_timeout,
                discovery=args.discovery, stop=stop)
            if not _report(result, args.quiet):
                return EXIT_NO_SUBSCRIBERS
            stats = player.play(stop, delay=args.delay)
            node.destroy_node()
    except ReplayError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    finally:
        rclpy.try_shutdown()
        if profile is not None:
            profile.unlink(missing_ok=True)
    if not args.quiet:
        print(f"published {stats.total} messages (+{stats.clock_messages} /clock) in "
              f"{stats.wall_s:.3f} s for {stats.bag_s:.3f} s of bag over {stats.loops} loop(s); "
              f"max lag {stats.max_lag_s * 1e3:.1f} ms" + (" (stopped)" if stats.stopped else ""))
    _report_waits(stats, args.quiet)
    return EXIT_OK


def _report_waits(stats: PlayStats, quiet: bool) -> None:
    """How long the replay waited for reliable subscribers (a warning for a timed-out one)."""
    pacer = stats.pacer
    if pacer is None:
        return
    for p in pacer.topics.values():
        if p.timed_out:
            print(f"{PROG}: warning: {p.describe(pacer.timeout)}", file=sys.stderr)
        elif p.waits and not quiet:
            print(p.describe(pacer.timeout))
    if not quiet:
        print(f"waited {pacer.waited_s:.3f} s in {pacer.waits} pause(s) for reliable "
              "subscribers' acknowledgements")


if __name__ == "__main__":
    sys.exit(main())
