"""What every SIL node shares at run time: the entry point, the executor, throttled warnings,
and the wait for subscribers before a node's first message.

Executor: ``rclpy.experimental.events_executor.EventsExecutor`` in its own loop
(``spin_until_future_complete`` with a short timeout, to look at the stop flag; its ``spin()``
busy-waits in rclpy 7.1 and burns a core): the cheapest wait measured
(``benchmarks/bench_wait.py``); ``EPW_EXECUTOR=single`` selects rclpy's
SingleThreadedExecutor instead.  Signals: SIGINT, SIGTERM and SIGHUP set a flag the loop
checks (rclpy's own handlers would shut the context
down before a node could finish its bag or wait for its last messages to be acknowledged).
"""

from __future__ import annotations

import gc
import math
import os
import signal
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rclpy.time import Time

from epw_core.errors import EpwError
from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_nodekit.params import (
    ROS_OWN_PARAMETERS,
    Spec,
    StartupError,
    check_overrides,
    format_help,
    non_ros_args,
    params_file_problem,
    params_files,
    parse_cpus,
    rcl_error_text,
    wants_help,
)

SPIN_TIMEOUT = 0.05  # s: how often the loop looks at the stop flag when idle
DIAGNOSTICS_PERIOD = 0.25  # s of wall time between /diagnostics messages (4 Hz)

OK, WARN, ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels
Report = tuple[int, str, dict[str, Any]]
"""(level, one-line message, key -> value) of a node's health, for /diagnostics."""


def make_executor() -> Any:
    """The SIL's executor (see the module doc)."""
    if os.environ.get("EPW_EXECUTOR", "events") == "single":
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor()
    from rclpy.experimental.events_executor import EventsExecutor

    return EventsExecutor()


class SilNode(Node):
    """Base of the SIL nodes: ``finished``/``exit_code`` end the loop, ``finish()`` runs once
    after it (on the end of the run or a signal), ``warn(key, text)`` throttles per problem."""

    finished: bool = False
    exit_code: int = 0
    commanders: frozenset[str] = frozenset()  # node names the drive obeys (parameter commander)
    _spin_future: Any = None  # what run_node's executor loop waits on (end_run completes it)

    def __init__(self, name: str, **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.part: Any = None  # this node's bag part (open_part), None if not recorded
        self.write_part: Callable[[str, bytes, int], None] = _no_part
        self.warn_period = 1.0
        self._warned: dict[str, list[float]] = {}  # key -> [last wall time, suppressed]
        self.problems: dict[str, int] = {}  # warn key -> how often (for /diagnostics)
        self._sim_clock: Any = None
        self._rt_pending = 0  # rt_priority still to enter (apply_scheduling, slack)
        self._adopt_sim_time()

    # --- simulated time --------------------------------------------------------------------
    def _adopt_sim_time(self) -> None:
        """With ``use_sim_time``, replace rclpy's own ``/clock`` subscription (its
        TimeSource) by :meth:`set_sim_time` from the stamps the node handles anyway: the
        clock reads the same, and each sample costs one DDS delivery and one Python
        deserialisation less."""
        source = getattr(self, "_time_source", None)
        sub = getattr(source, "_clock_sub", None)
        if source is not None and sub is not None and self.get_parameter("use_sim_time").value:
            self.destroy_subscription(sub)
            source._clock_sub = None
            self._sim_clock = self.get_clock()

    def apply_scheduling(self, values: dict[str, Any]) -> None:
        """Apply the ``cpu_affinity`` and (where declared) ``idle_priority`` parameters to
        every thread of the process (:func:`pin_cpus`, :func:`idle_priority`) now, and
        ``rt_priority`` at the first :meth:`slack`, once the loop is closed end to end: a
        start-up (discovery, matching, polling for subscribers) at real-time priority, with
        both real-time nodes on one CPU, can hold off the other node's start-up behind it."""
        cpus = pin_cpus(values["cpu_affinity"])
        if cpus is not None:
            self.get_logger().info(f"cpu_affinity: CPUs {sorted(cpus)}")
        if values.get("idle_priority"):
            idle_priority(self.get_logger())
        self._rt_pending = int(values.get("rt_priority") or 0)

    def set_sim_time(self, t_ns: int) -> None:
        """Set the node's clock (``use_sim_time``) to simulated time ``t_ns``."""
        if self._sim_clock is not None:
            self._sim_clock.set_ros_time_override(Time(nanoseconds=t_ns))

    # --- recording ---------------------------------------------------------------------
    def open_part(self, folder: str, topics: Sequence[str]) -> None:
        """Record into a bag part ``folder/<node name>`` (``record_dir``; empty: nothing):
        :attr:`write_part` ``(topic, bytes, log time ns)`` then writes one message
        in-process (about 1 µs; ``epw_bag.merge``).  A node started again in
        the same run (a restart) writes a part of its own, ``<node name>.1`` and on."""
        if not folder:
            return
        from epw_bag.merge import PartWriter

        name, i = self.get_name(), 0
        while (Path(folder) / name).exists():
            i += 1
            name = f"{self.get_name()}.{i}"
        try:
            self.part = PartWriter(folder, name, [*topics, c.DIAGNOSTICS])
        except EpwError as err:
            raise StartupError(f"parameter record_dir={folder!r}: {err}") from err
        self.write_part = self.part.write
        self.get_logger().info(f"recording into {self.part.path}")

    def record(self, topic: str, data: bytes) -> None:
        """Log an input as it arrived (any bytes) into the bag part at
        :meth:`record_time_ns`; a failed write is warned about, never raised."""
        if self.part is None:
            return
        try:
            self.part.write_received(topic, data, self.record_time_ns())
        except (EpwError, OSError) as err:
            self.warn(f"record{topic}", f"{topic}: not recorded ({err})")

    def record_time_ns(self) -> int:
        """Log time of what the node records now (ns): its clock, simulated time under
        ``use_sim_time`` (the plant, which owns simulated time, overrides it)."""
        return max(0, self.get_clock().now().nanoseconds)

    def close_part(self) -> None:
        """Finish the bag part (after the node's last message)."""
        if self.part is not None:
            part, self.part = self.part, None
            self.write_part = _no_part
            part.close()

    # --- health --------------------------------------------------------------------------
    def start_diagnostics(self, report: Callable[[], Report],
                          period: float = DIAGNOSTICS_PERIOD, deferred: bool = False) -> None:
        """Publish ``report()`` on ``/diagnostics`` every ``period`` s of wall time (a
        steady-clock timer: also while simulated time stands still) and once more from
        :meth:`publish_diagnostics` at the end.

        ``deferred`` (a node on the real-time loop): a tick only marks the report due, and
        the node's next :meth:`slack` (a call where the node has time: its command just
        sent, or the plant's commands just in) publishes it; a report still due at the next
        tick (no slack came) goes out then."""
        spec = c.AUXILIARY_TOPICS[c.DIAGNOSTICS]
        self._diag_pub = self.create_publisher(spec.msg_class, spec.name, spec.qos)
        self._diag_report = report
        self._diag_deferred = deferred
        self._diag_due = False
        self.create_timer(period, self._diagnostics_tick,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _diagnostics_tick(self) -> None:
        if self._diag_deferred and not self._diag_due:
            self._diag_due = True
            return
        self.publish_diagnostics()

    def slack(self) -> None:
        """The node has time now (see :meth:`start_diagnostics`): publish what is due; the
        first time, enter the ``rt_priority`` of :meth:`apply_scheduling`."""
        if self._rt_pending:
            rt_priority(self._rt_pending, self.get_logger())
            self._rt_pending = 0
        if self._diag_due:
            self.publish_diagnostics()

    def publish_diagnostics(self) -> None:
        """One DiagnosticArray with this node's status (name = the node's full name)."""
        self._diag_due = False
        level, text, values = self._diag_report()
        data = codec.diagnostic_array(
            self.diagnostics_stamp(), level, self.get_fully_qualified_name().lstrip("/"),
            text, "epw-sil", [(k, str(v)) for k, v in values.items()])
        self._diag_pub.publish(data)
        self.write_part(c.DIAGNOSTICS, data, self.record_time_ns())

    def diagnostics_stamp(self) -> int:
        """Stamp (ns) of this node's /diagnostics: :meth:`record_time_ns`."""
        return self.record_time_ns()

    def problem_report(self, state: str, values: dict[str, Any] | None = None) -> Report:
        """A node's health from the problems :meth:`warn` counted: OK when none, else WARN
        with the count per problem (the node's ``values`` first)."""
        out: dict[str, Any] = {"state": state, **(values or {})}
        out.update({f"refused_{k}": v for k, v in sorted(self.problems.items())})
        if self.problems:
            n = sum(self.problems.values())
            return WARN, f"{state}; {n} input(s) refused or problems (see values)", out
        return OK, state, out

    def warn(self, key: str, text: str) -> None:
        """Log ``text`` now if problem ``key`` was not logged within ``warn_period`` s."""
        now = time.monotonic()
        entry = self._warned.get(key)
        if entry is not None and now - entry[0] < self.warn_period:
            entry[1] += 1
            self.problems[key] += 1
            return
        self.problems[key] = self.problems.get(key, 0) + 1
        suppressed = 0 if entry is None else int(entry[1])
        self._warned[key] = [now, 0]
        more = f" (+{suppressed} more since the last report)" if suppressed else ""
        self.get_logger().warning(text + more)

    def end_run(self) -> None:
        """Mark the node finished and return from the executor's loop at once."""
        self.finished = True
        if self._spin_future is not None and not self._spin_future.done():
            self._spin_future.set_result(None)

    def start(self, stop: Callable[[], bool]) -> None:
        """Called once before the loop spins (override); ``stop()`` tells of a signal."""

    def finish(self, executor: Any) -> None:
        """Called once when the loop ends (override)."""

    # --- readiness -----------------------------------------------------------------------
    def role_nodes(self, topic: str) -> set[tuple[str, str]]:
        """(namespace, name) of the nodes publishing ``topic`` (from the ROS graph)."""
        return {(i.node_namespace, i.node_name) for i in self.get_publishers_info_by_topic(topic)}

    def subscribers_ready(
        self,
        pubs: Sequence[tuple[Any, str, str | None, bool]],
        others: int,
    ) -> str | None:
        """None when every ``(publisher, topic, peer_role_topic, strict)`` can deliver: some
        node publishes ``peer_role_topic`` (the peer, e.g. the controller: cmd_voltage) and,
        if ``strict``, every such node subscribes to ``topic``; ``others`` nodes besides the
        SIL's subscribe to ``topic``; and the publisher is matched with every subscription
        the graph shows for it.  Otherwise what is still missing.

        ``strict`` matters: DDS announces a node's publications and its subscriptions on two
        separate discovery channels, so a peer seen publishing may not be seen (or matched)
        as a subscriber yet, and a volatile message sent then is lost for it."""
        sil_roles = {c.DRIVE_STATE, c.DRIVE_COMMAND, c.WHEEL_REFERENCE}
        sil_nodes: set[tuple[str, str]] = set()
        for t in sil_roles:
            sil_nodes |= self.role_nodes(t)
        for pub, topic, role, strict in pubs:
            subs = self.get_subscriptions_info_by_topic(topic)
            nodes = {(i.node_namespace, i.node_name) for i in subs}
            if role is not None:
                peers = self.role_nodes(role)
                # only the SIL's own nodes (for commands: the commander) count as peers
                # that must subscribe: an outside node that merely publishes must not hold
                # up the start
                if role in c.COMMAND_TOPICS and self.commanders:
                    peers = {p for p in peers if p[1] in self.commanders}
                elif strict:
                    peers = {p for p in peers if p[1] in c.SIL_NODES | self.commanders}
                if not peers:
                    return f"no node publishes {role} yet"
                missing = peers - nodes if strict else set()
                if missing:
                    names = ", ".join(sorted(f"{ns.rstrip('/')}/{n}" for ns, n in missing))
                    return f"{topic}: {names} (publishing {role}) not subscribed yet"
            if len(nodes - sil_nodes) < others:
                return f"{topic}: {len(nodes - sil_nodes)} of {others} recorder(s) subscribed"
            if pub.get_subscription_count() < len(subs):
                return f"{topic}: {pub.get_subscription_count()} of {len(subs)} matched"
        return None

    def wait_subscribers(
        self, pubs: Sequence[tuple[Any, str, str | None, bool]], others: int,
        stop: Callable[[], bool], timeout: float = math.inf, report_every: float = 5.0,
    ) -> tuple[bool, str | None]:
        """Block (polling every 5 ms) until :meth:`subscribers_ready`; log what is missing
        every ``report_every`` s.  (True, None) when ready; (False, None) if ``stop()``
        became true first; (False, what is missing) after ``timeout`` s of wall time."""
        t0 = time.monotonic()
        t_report = t0 + report_every
        while not stop():
            why = self.subscribers_ready(pubs, others)
            if why is None:
                return True, None
            now = time.monotonic()
            if now - t0 >= timeout:
                return False, why
            if now >= t_report:
                self.get_logger().info(f"waiting before the first message: {why}")
                t_report += report_every
            time.sleep(0.005)
        return False, None

    def when_subscribers_ready(
        self, pubs: Sequence[tuple[Any, str, str | None, bool]], others: int,
        then: Callable[[str | None], None], timeout: float = math.inf,
        report_every: float = 5.0, period: float = 0.005,
    ) -> None:
        """:meth:`wait_subscribers` for a callback, without blocking the executor: look now,
        then every ``period`` s on a steady-clock timer (rclpy has no callback for graph
        changes), and call ``then(None)`` once ready or ``then(what is missing)`` after
        ``timeout`` s of wall time.  A signal ends the spin loop, and with it the wait."""
        why = self.subscribers_ready(pubs, others)
        if why is None:
            then(None)
            return
        t0 = time.monotonic()
        t_report = [t0 + report_every]
        timer: Any = None

        def look() -> None:
            why = self.subscribers_ready(pubs, others)
            now = time.monotonic()
            if why is not None and now - t0 < timeout:
                if now >= t_report[0]:
                    self.get_logger().info(f"waiting before the first message: {why}")
                    t_report[0] += report_every
                return
            self.destroy_timer(timer)
            then(why)
        timer = self.create_timer(period, look, clock=Clock(clock_type=ClockType.STEADY_TIME))


def _no_part(_topic: str, _data: bytes, _log_time_ns: int) -> None:
    """``write_part`` of a node that does not record."""


def _threads() -> list[int]:
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [0]


def pin_cpus(text: str) -> set[int] | None:
    """Apply a ``cpu_affinity`` value to every thread of this process (the DDS threads too;
    threads started later inherit it).  None when ``text`` is empty (nothing changed)."""
    if not text.strip():
        return None
    cpus = parse_cpus(text, os.sched_getaffinity(0))
    for tid in _threads():
        os.sched_setaffinity(tid, cpus)
    return cpus


def idle_priority(logger: Any) -> None:
    """Put every thread of this process (the DDS receive and event threads too, not only
    the caller) and those it starts later at SCHED_IDLE: it runs on what CPU the others
    leave.  Logs a warning where the policy is not available."""
    try:
        for tid in _threads():
            os.sched_setscheduler(tid, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError) as err:
        logger.warning(f"idle_priority: not available here ({err})")


def rt_priority(priority: int, logger: Any) -> bool:
    """Put every thread of this process (the DDS threads too) and those it starts later at
    SCHED_RR ``priority``: they preempt every normal process on their CPU.  Round robin, not
    FIFO: threads of one priority on one CPU (plant and controller share it) take turns
    every ``sched_rr_timeslice_ms`` (100 ms), so one that spins (a middleware lock's busy
    wait) delays the others instead of holding them off for good; a thread that blocks
    before its slice is out, as the loop's do, runs exactly as under FIFO.  The kernel still
    leaves normal processes 5 % of each second (``sched_rt_runtime_us``).  False, with a
    warning, where it is refused."""
    try:
        for tid in _threads():
            os.sched_setscheduler(tid, os.SCHED_RR, os.sched_param(priority))
    except (AttributeError, OSError) as err:
        logger.warning(f"rt_priority {priority}: not available here ({err}); running on the "
                       "normal scheduler (real time may miss deadlines under load)")
        return False
    logger.info(f"rt_priority: SCHED_RR {priority}")
    return True


_stop: dict[str, Any] = {"flag": False, "signal": 0}
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
"""The signals that end a node cleanly (SIGHUP too: a closed terminal finishes the bag)."""


def stop_requested() -> bool:
    """True once SIGINT, SIGTERM or SIGHUP arrived."""
    return _stop["flag"]


def _on_signal(signum: int, _frame: Any) -> None:
    _stop["flag"] = True
    _stop["signal"] = signum


def install_signal_handlers() -> None:
    """Let :data:`STOP_SIGNALS` set the stop flag instead of ending the process."""
    for sig in STOP_SIGNALS:
        signal.signal(sig, _on_signal)


def _init_rclpy(args: list[str]) -> str | None:
    """``rclpy.init`` with ``args``; None, or rcl's reason in one line if it refuses them
    (rcl's own ``[ERROR]`` log lines on stderr are dropped with it)."""
    sys.stderr.flush()
    saved = os.dup(2)
    reason = None
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except Exception as err:  # RCLError: a malformed -p, --params-file, -r ...
            reason = rcl_error_text(str(err))
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        if reason is None:  # keep what rcl said on a successful start (warnings)
            held.seek(0)
            text = held.read()
            if text:
                os.write(2, text)
    return reason


def _check_names(name: str, specs: Sequence[Spec]) -> None:
    """StartupError if the command line sets a parameter node ``name`` would not have
    (``specs`` and rclpy's own): the overrides are read from a probe node of that name (rcl
    picks a ``--params-file`` entry by node name), which is destroyed at once."""
    probe = rclpy.create_node(name, start_parameter_services=False, enable_rosout=False)
    try:
        known = {*probe._parameters, *ROS_OWN_PARAMETERS, *(s.name for s in specs)}
        check_overrides(probe._parameter_overrides, known)
    finally:
        probe.destroy_node()


def run_node(prog: str, factory: Callable[[], SilNode], argv: list[str] | None = None, *,
             specs: Callable[[], Sequence[Spec]] | None = None, about: str = "",
             scenario: bool = True, command: str | None = None) -> int:
    """Entry point: init rclpy with ``argv`` (``--ros-args`` ...), build the node, spin until
    it is finished or a signal arrives, then ``finish`` it.  ``prog`` is the node's name.

    ``-h``/``--help`` prints the usage of ``python -m command`` (default ``prog``),
    ``about`` and every parameter of ``specs()`` and returns 0 without starting ROS.  A
    StartupError (bad parameter), a parameter name the node does not have, a missing or
    malformed ``--params-file``, a command line rcl refuses or an argument outside
    ``--ros-args`` print one line and return 2."""
    args = sys.argv if argv is None else [prog, *argv]
    if wants_help(args[1:]):
        print(format_help(command or prog, about, specs() if specs else [],
                          scenario=scenario))
        return 0
    extra = non_ros_args(args[1:])
    if extra:
        print(f"{prog}: error: unrecognized arguments: {' '.join(extra)} (parameters go "
              "after --ros-args; --help lists them)", file=sys.stderr, flush=True)
        return 2
    install_signal_handlers()
    for path in params_files(args):
        problem = params_file_problem(path)
        if problem:
            print(f"{prog}: error: {problem}", file=sys.stderr, flush=True)
            return 2
    reason = _init_rclpy(args)
    if reason is not None:
        print(f"{prog}: error: command line: {reason}", file=sys.stderr, flush=True)
        return 2
    node: SilNode | None = None
    try:
        try:
            if specs is not None:  # before the node exists: it logs, the recorder makes a bag
                _check_names(prog, specs())
            node = factory()
            check_overrides(getattr(node, "_parameter_overrides", {}),
                            getattr(node, "_parameters", {}))
        except StartupError as err:
            print(f"{prog}: error: {err}", file=sys.stderr, flush=True)
            return 2
        executor = make_executor()
        executor.add_node(node)
        # the EventsExecutor hands the node's callbacks to the middleware in its loop, not in
        # add_node: do it now, before start() serves anything, not while the first answers
        # come in (a command that came then has been seen only at the executor's next change
        # of timers, a real-time plant's sample 0 past its start-up timeout)
        executor.spin_once(timeout_sec=0)
        # what start-up built lives for the run: out of the collector's sight, so that a
        # full collection scans only what the loop allocates (a collection of everything
        # rclpy and numpy hold is milliseconds, a burst of late samples at 1 kHz)
        gc.collect()
        gc.freeze()
        node.start(stop_requested)
        # callbacks (and timers) run in the executor's C++ loop, no return to Python per
        # message; back every SPIN_TIMEOUT to look at the stop flag
        spin_until = executor.spin_until_future_complete
        while not node.finished and not _stop["flag"]:
            node._spin_future = Future()
            spin_until(node._spin_future, timeout_sec=SPIN_TIMEOUT)
        node.finish(executor)
        node.close_part()
        executor.remove_node(node)
        executor.shutdown()
        if os.environ.get("EPW_CPU_REPORT"):
            t = os.times()
            node.get_logger().info(f"cpu time: user {t.user:.3f} s, system {t.system:.3f} s")
        return node.exit_code
    finally:
        if node is not None:
            node.close_part()  # (an exception: what was recorded is kept)
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
