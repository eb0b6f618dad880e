"""The drill's outside node: an rclpy node on the SIL's domain that publishes what a fault
needs (rogue commands, bad stamps, floods) and watches the graph's samples."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_sil.faults.probe import PLANT_TOPICS, PY, TS, sil_config
from epw_sil.launcher import SilRun, ros_context, sil_env


class Outsider:
    """An outside rclpy node on a SIL's domain (the drill's rogue / flooder)."""

    def __init__(self, domain: int, name: str) -> None:
        from rclpy.experimental.events_executor import EventsExecutor
        from rclpy.node import Node

        self.ctx = ros_context(domain)
        self.node = Node(name, context=self.ctx)
        self.ex = EventsExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.last: dict[str, bytes] = {}
        self.own: set[bytes] = set()  # what it published (see :meth:`sent`)
        self.pubs: dict[str, Any] = {}
        self.watcher: Any = None  # a second node: the plant's watcher (hold_plant)
        self._held: list[Any] = []
        self.events = 0  # callbacks run (spin drains them)

    def follow(self) -> None:
        """Follow the run: the plant's state (a control topic, sent every sample) gives
        :meth:`k`.  (The start-up handshakes name their peers, the commander and the SIL's
        nodes, so an outside node publishing on the SIL's topics needs no subscription to
        let a run start: fault publisher_only_wheel_states.)"""
        self.watch(c.TOPICS[c.DRIVE_STATE])

    def subscribe(self, spec: Any, callback: Any) -> Any:
        """A raw subscription whose callback counts as an event for :meth:`spin`."""
        def on_message(data: bytes) -> None:
            self.events += 1
            callback(data)
        return self.node.create_subscription(spec.msg_class, spec.name, on_message,
                                             spec.qos, raw=True)

    def watch(self, spec: Any) -> None:
        """Keep the latest message on ``spec``'s topic that is not this node's own (it hears
        what it publishes there)."""
        def keep(data: bytes, t: str = spec.name) -> None:
            if data not in self.own:
                self.last[t] = data
        self.subscribe(spec, keep)

    def sent(self, data: bytes) -> None:
        """Note ``data`` as published by this node (as sent and as DDS pads it, to a
        multiple of 4 bytes)."""
        self.own.update((data, data + b"\0" * (-len(data) % 4)))

    def hold_plant(self) -> None:
        """Subscribe a second node of this process to every topic of the plant: a plant run
        with ``wait_for_subscribers:=1`` serves sample 0 only once it is matched.  (A node
        that publishes a control topic, as the rogue does, counts as a SIL peer there, not
        as a subscriber besides them: hence a node of its own that publishes nothing.)"""
        from rclpy.node import Node

        if self.watcher is None:
            self.watcher = Node(f"{self.node.get_name()}_watcher", context=self.ctx)
            self.ex.add_node(self.watcher)
        for t in PLANT_TOPICS:
            spec = c.topic(t)
            self._held.append(self.watcher.create_subscription(
                spec.msg_class, t, lambda _d: None, spec.qos, raw=True))

    def release_plant(self) -> None:
        """Drop the subscriptions of :meth:`hold_plant` (the views then go unpublished
        again, as in a run nobody watches)."""
        for sub in self._held:
            self.watcher.destroy_subscription(sub)
        self._held = []

    def publisher(self, topic: str) -> Any:
        spec = c.TOPICS[topic]
        p = self.pubs[topic] = self.node.create_publisher(spec.msg_class, topic, spec.qos)
        return p

    def k(self, topic: str = c.DRIVE_STATE) -> int:
        """The sample of the latest message on ``topic`` (-1 before any)."""
        data = self.last.get(topic)
        if data is None:
            return -1
        try:
            return codec.stamp_ns(data) // TS
        except codec.CdrError:  # (not the SIL's: another outside node's)
            return -1

    def spin(self, t: float = 0.001, most: int = 2000) -> None:
        """Wait up to ``t`` s for a callback, then run every one pending (at most ``most``):
        a flooder hears its own messages on the topics it follows, one a callback."""
        self.ex.spin_once(timeout_sec=t)
        for _ in range(most):
            before = self.events
            self.ex.spin_once(timeout_sec=0.0)
            if self.events == before:
                return

    def close(self) -> None:
        """Leave the graph: the executor, the nodes, then the context (its DDS participant
        goes with it: nothing of this node lingers into the next fault)."""
        try:
            self.ex.shutdown(timeout_sec=1.0)
            if self.watcher is not None:
                self.watcher.destroy_node()
            self.node.destroy_node()
        finally:
            self.ctx.try_shutdown()
            self.ctx.destroy()  # (rcl's context fini: the participant leaves now, not at GC)


def _start_with(d: Path, scn: Path, out: Outsider, domain: int, topics: Any,
                recorder: str = "parts", pace: int = 0) -> tuple[SilRun, dict[str, Any]]:
    """A SIL whose first sample waits until the outside node's publishers on ``topics`` are
    matched by the SIL's nodes: the outside node sees the run from sample 0.

    ``recorder="node"``: the recorder process subscribes to every topic, so the plant starts
    once it matched them all.  ``"parts"`` (no recorder process): only the plant takes
    ``/epw/drive/cmd_voltage``, so the plant starts first, with ``wait_for_subscribers:=1``
    (and no recorder window): it serves sample 0 once :meth:`Outsider.hold_plant` subscribed,
    which happens after every publisher is matched.  ``pace`` (parts): the plant's
    ``recorder_window``: it stays that many samples ahead of the progress the outside node
    publishes on ``/epw/recorder/progress`` (signed with the run's key) at most (the flood's
    pacing; 0: off).  ``/clock``
    has no subscriber without the recorder process (no SIL node acts on it): its publisher is
    not waited for then."""
    logs = d / "logs"
    pubs = {t: out.publisher(t) for t in topics}
    parts = recorder == "parts"
    waited = {t: p for t, p in pubs.items() if not (parts and t == c.CLOCK)}
    params: dict[str, dict[str, object]] = {
        "plant": {"wait_for_subscribers": 1, "recorder_window": pace}} if parts else {}
    sil = SilRun(sil_config(scn, bag=d / "bag", recorder=recorder, params=params),
                 logs, sil_env(logs, domain), python=PY, start_plant=False)
    deadline = time.monotonic() + 90
    try:
        if parts:
            sil.start_plant()
        while any(p.get_subscription_count() < 1 for p in waited.values()):
            if time.monotonic() > deadline:
                raise RuntimeError("the outside node's publishers were not matched: "
                                   + ", ".join(t for t, p in waited.items()
                                               if p.get_subscription_count() < 1))
            out.spin(0.005)
        for _ in range(40):  # (discovery from the other side)
            out.spin(0.005)
        if parts:
            out.hold_plant()
            while "step 0" not in sil.log("plant"):
                if time.monotonic() > deadline or sil.procs["plant"].poll() is not None:
                    raise RuntimeError("the plant did not serve sample 0: "
                                       + sil.log("plant")[-400:])
                out.spin(0.005)
            out.release_plant()
        else:
            sil.start_plant()
    except BaseException:
        sil.stop()
        raise
    return sil, pubs
