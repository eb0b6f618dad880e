"""Wall-clock liveness of the plant's peers: in lockstep, no step for ``peer_timeout`` s means
a lost controller or reference node; in real time, no valid command within
``startup_timeout`` s of the start.

The first sample is still start-up: its commands need every discovery link of the graph
(reference node -> controller -> plant), and the plant sees only its own, so before the
first step the lockstep waits ``max(peer_timeout, startup_timeout)``.  (A DDS participant
that misses its peers' first announcements finds them at the next periodic one: seconds
later, on a loaded machine more than ``peer_timeout``.)

To tell a silent reference node from a silent controller without a subscription on the
per-sample path, the node subscribes to the (transient local) reference only while a peer
looks lost (:meth:`PeerWatch.wants_probe`) and feeds what it receives to
:meth:`PeerWatch.reference`, and when the probe matched a writer to
:meth:`PeerWatch.probe_matched`.  A probe that matched a writer and got nothing within
PROBE_QUIET s speaks of a dead writer (a killed node stays known to DDS until its lease
ends, and keeps no history); one that matched no writer yet says nothing (a new reader's
discovery takes seconds on a loaded machine), and the controller is named then.  Times are
explicit inputs (s of one wall clock), stamps in ns.
"""

from __future__ import annotations

from collections.abc import Iterable

PROBE_QUIET = 0.2  # s without a reference after which the probe's history is taken as read
REPORT_EVERY = 5.0  # s between two reports of a wait for the first command


class PeerWatch:
    """When the lockstep has waited too long, and for whom."""

    def __init__(self, peer_timeout: float, startup_timeout: float) -> None:
        self.peer_timeout = peer_timeout
        self.startup_timeout = startup_timeout
        self.t_start = 0.0  # when the run started (s)
        self.t_progress = 0.0  # when the plant last stepped (s)
        self.has_stepped = False  # a first step was made: start-up is over
        self.probing = False  # the reference probe is subscribed
        self.ref_seen = -1  # newest reference stamp the probe saw (ns)
        self.ref_rx = 0.0  # when the probe last received one (s)
        self.matched_at: float | None = None  # when the probe first matched a writer (s)
        self.t_report = 0.0  # when the next report of a wait for the first command is due (s)

    def start(self, now: float) -> None:
        self.t_start = self.t_progress = now
        self.t_report = now + REPORT_EVERY

    def stepped(self, now: float) -> None:
        """The plant made a step (or was released to go on) at ``now``."""
        self.t_progress = now
        self.has_stepped = True

    @property
    def timeout(self) -> float:
        """The lockstep's wait for the commands of the current sample (s)."""
        if self.has_stepped:
            return self.peer_timeout
        return max(self.peer_timeout, self.startup_timeout)

    def reference(self, stamp: int | None, now: float) -> None:
        """The probe received a reference stamped ``stamp`` ns (None: malformed)."""
        self.ref_rx = now
        if stamp is not None:
            self.ref_seen = max(self.ref_seen, stamp)

    def probe_matched(self, now: float) -> None:
        """The probe matched a reference writer at ``now`` (its history, if any, follows)."""
        if self.matched_at is None:
            self.matched_at = now

    def wants_probe(self, now: float) -> bool:
        """True (once) when the node should subscribe to the reference: half the
        :attr:`timeout` has passed without a step."""
        if self.probing or now - self.t_progress <= 0.5 * self.timeout:
            return False
        self.probing = True
        return True

    def peer_lost(self, now: float, now_ns: int) -> bool:
        """Lockstep: no step for :attr:`timeout` s at sample time ``now_ns``, and the probe
        is not still receiving the reference node's history (oldest first; it gets until
        it goes quiet for PROBE_QUIET s, or two timeouts in all).  A probe that matched a
        writer and got nothing for PROBE_QUIET s has nothing to wait for (a dead writer keeps
        no history); one that matched none yet waits up to two timeouts for discovery."""
        waited = now - self.t_progress
        timeout = self.timeout
        if waited <= timeout:
            return False
        if waited >= 2 * timeout or self.ref_seen >= now_ns:
            return True
        if self.ref_seen < 0:  # (no probe, or start-up, where nothing flowed yet: no wait)
            return not (self.probing and self.has_stepped) or (
                self.matched_at is not None and now - self.matched_at >= PROBE_QUIET)
        return now - self.ref_rx >= PROBE_QUIET

    def first_command_report(self, now: float, armed: bool) -> float | None:
        """Real time: the seconds waited so far for the first valid command when a report of
        that wait is due (every :data:`REPORT_EVERY` s from the start), else None."""
        if armed or self.has_stepped or now < self.t_report:
            return None
        self.t_report += REPORT_EVERY * (1 + int((now - self.t_report) // REPORT_EVERY))
        return now - self.t_start

    def no_first_command(self, now: float, armed: bool) -> bool:
        """Real time: the drive is not ``armed`` (no valid command yet) ``startup_timeout``
        s after the start."""
        return not armed and now - self.t_start > self.startup_timeout

    def missing(self, commanding: Iterable[str], commanders: frozenset[str],
                reference_up: bool, now_ns: int) -> str:
        """Who the lockstep waits for: ``commanding`` are the nodes publishing cmd_voltage,
        ``reference_up`` whether any node publishes the reference (both from the graph)."""
        cmd = set(commanding)
        ours = sorted(cmd & commanders) if commanders else sorted(cmd)
        if not ours:
            names = ",".join(sorted(commanders)) or "any"
            return f"controller ({names}) is gone: no commander publishes cmd_voltage"
        unknown = (self.probing and self.has_stepped and self.ref_seen < 0
                   and self.matched_at is None)
        if not reference_up or (self.probing and self.ref_seen < now_ns and not unknown):
            last = "none" if self.ref_seen < 0 else f"up to t={self.ref_seen * 1e-9:.3f} s"
            return (f"reference node lost (references seen: {last}): the controller "
                    f"{','.join(ours)} has no input for t={now_ns * 1e-9:.3f} s")
        return (f"controller {','.join(ours)} sent no valid command (it is still in the ROS "
                "graph; a killed process stays there until its DDS lease ends)")
