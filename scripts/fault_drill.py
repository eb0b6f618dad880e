#!/usr/bin/env python3
"""Fault drill: inject each fault into a fresh SIL and judge the outcome against its expectation.

    scripts/fault_drill.py [--only NAME ...] [--out DIR] [--quick] [--list]

Every fault runs in its own SIL on its own ``ROS_DOMAIN_ID`` (``next_domain()``, the
environment of ``sil_env``), its work under ``DIR/<fault>/`` (bag, node logs, plant timing).
With ``ROS_DOMAIN_ID`` set every fault runs on that one domain: then the drill waits, before
each fault, until the previous fault's nodes (a SIGKILLed one lingers until its DDS lease
ends) are gone from the graph.  Recording: the SIL's default, each node's bag part merged at
the end (``SilConfig.recorder = "parts"``); the faults about the recorder process itself run
with ``recorder = "node"`` (``epw_msgs_py/runtime/drill.py``).
Prints a Markdown table (fault | time to detect | outcome | messages lost | exit code |
verdict) and the failed checks, and writes ``DIR/drill.md`` and ``DIR/drill.json`` (raw
figures and every check per fault).  ``--quick``: a subset that runs in about 1.5 min.
Faults, expectations and verdicts: ``epw_msgs_py/drill.py`` (``--list`` prints them).
Exit code 0 when every verdict is PASS, 1 otherwise, 2 for bad options.

"messages lost": over the per-sample topics (one message per sample k = 0..n, stamp k Ts)
of the nodes that ran to the end, the samples missing from the bag; outside nodes' messages
(in a parts bag only the commands the plant and the operator inputs the reference node
received) are told from the SIL's by their exact bytes.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import re
import signal
import struct
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import _epw_venv  # first: the project's venv, this checkout on sys.path

ROOT = _epw_venv.ROOT
from epw_msgs_py import codec  # noqa: E402
from epw_msgs_py import contract as c  # noqa: E402
from epw_msgs_py.runtime import drill  # noqa: E402
from epw_msgs_py.runtime.launcher import SilConfig, SilRun, next_domain, ros_context, sil_env  # noqa: E402

NS = 1_000_000_000
TS = 1_000_000  # the scenarios' 1 ms
HUGE_NS = (2**31 - 1) * NS
PY = sys.executable


# --- helpers --------------------------------------------------------------------------------
def _scenario(d: Path, text: str) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    p = d / "scenario.yaml"
    p.write_text(text)
    return p


PLANT_TOPICS = (*codec.PLANT_PAYLOAD_TOPICS, *codec.VOLTAGE_PAYLOAD_TOPICS, c.PLANT_STATS)
"""Every topic the plant publishes (a plant with wait_for_subscribers waits on each)."""
PACE_WINDOW = 150  # samples a flooded plant may run ahead of the flooder (recorder_window)
OUTSIDERS = ("rogue", "bad_stamps", "publisher_only", "hostile")
"""The drill's own outside nodes (and their ``_watcher`` nodes)."""


def _start(d: Path, scn: Path | None, **kw: Any) -> SilRun:
    logs = d / "logs"
    kw.setdefault("bag", d / "bag")
    return SilRun(SilConfig(scenario=scn, **kw), logs, sil_env(logs, next_domain()), python=PY)


def _merge_figures(sil: SilRun) -> dict[str, Any] | None:
    """The merge of the run's bag parts (recorder ``parts``): parts, incomplete ones, total."""
    r = sil.merge_report
    if r is None:
        return None
    return {"parts": list(r.parts), "incomplete": [list(x) for x in r.incomplete],
            "total": r.total, "notes": list(r.notes)}


def _until(pred: Any, timeout: float, what: str, step: float = 0.005) -> float:
    """Wait for ``pred()``; the monotonic time it became true (RuntimeError on timeout)."""
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise RuntimeError(what)
        time.sleep(step)
    return time.monotonic()


def _end(sil: SilRun, timeout: float = 120.0) -> dict[str, int | None]:
    """Wait for the plant, then stop the others (what is left of them) like SilRun.wait."""
    try:
        sil.procs["plant"].wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        pass
    sil._stop(["plant"], grace=10.0)
    sil._stop(["trajectory", "controller"])
    sil._stop(["recorder"])
    sil.merge()  # recorder "parts": the nodes' parts into the run's bag (SilError: a FAIL)
    return {n: p.returncode for n, p in sil.procs.items()}


def _drive(sil: SilRun) -> dict[str, Any]:
    try:
        return json.loads(sil.timing_file.read_text())["drive"]
    except (OSError, ValueError, KeyError):
        return {}


def _tracebacks(sil: SilRun) -> list[str]:
    return [n for n in sil.procs if "Traceback" in sil.log(n)]


def _n_of(scn: Path) -> int:
    from epw_sil.scenario import load_scenario

    return load_scenario(scn).n_steps


def _bag_stamps(bag: Path, exclude: dict[str, set[bytes]] | None = None,
                tolerant: bool = False) -> tuple[dict[str, list[int]], dict[str, list[bytes]]]:
    """Per topic the header stamps (ns) in the bag, without the outside nodes' messages
    (``exclude``: their exact bytes); also the wheel_states payloads kept."""
    from epw_msgs_py.runtime.recorder import read_stamp
    from epw_msgs_py.storage.reader import open_bag

    exclude = exclude or {}
    stamps: dict[str, list[int]] = {}
    ws: dict[str, list[bytes]] = {c.WHEEL_STATES: []}
    with open_bag(bag, tolerant=tolerant) as b:
        want = [t for t in drill.SAMPLE_TOPICS if t in b.topics]
        for topic, _lt, data in b.messages(want):
            if data in exclude.get(topic, ()):
                continue
            st = read_stamp(data)
            if st is not None:
                stamps.setdefault(topic, []).append(st)
            if topic == c.WHEEL_STATES:
                ws[topic].append(data)
    return stamps, ws


def _wheels(payloads: list[bytes]) -> tuple[dict[int, tuple], list[str]]:
    """stamp -> (angles, speeds) of the SIL's wheel_states; problems (undecodable, two
    different messages for one stamp)."""
    out: dict[int, tuple] = {}
    problems: list[str] = []
    undecodable = [0]
    for data in payloads:
        try:
            st, pos, vel = codec.decode_wheel_states(data)
        except Exception:  # noqa: BLE001 (the plant never sends one: an outsider's)
            undecodable[0] += 1
            continue
        if st in out and out[st] != (pos, vel):
            problems.append(f"two different wheel_states for t={st * 1e-9:.3f} s")
        out[st] = (pos, vel)
    if undecodable[0]:
        problems.append(f"note: {undecodable[0]} undecodable wheel_states (not the plant's) "
                        "skipped")
    return out, problems


def _compare_offline(scn: Path, wheels: dict[int, tuple], problems: list[str]
                     ) -> dict[str, Any]:
    from epw_sil.offline import run
    from epw_sil.scenario import load_scenario

    recs: list[Any] = []
    run(load_scenario(scn), recs.append)
    mismatch = next((p for p in problems if not p.startswith("note:")), None)
    for r in recs:
        got = wheels.get(r.t_ns)
        if got != (tuple(r.out.wheel_angle), tuple(r.out.wheel_speed)):
            mismatch = mismatch or (f"t={r.t_ns * 1e-9:.3f} s: bag {got}, offline "
                                    f"{(tuple(r.out.wheel_angle), tuple(r.out.wheel_speed))}")
            break
    return {"bit_for_bit": mismatch is None, "mismatch": mismatch, "offline_samples": len(recs),
            "wheel_states_notes": [p for p in problems if p.startswith("note:")]}


def _in_bag(bag: Path, sent: dict[str, set[bytes]]) -> dict[str, list[tuple[int, bytes]]]:
    """Per topic, the (log time, bytes) of the bag's messages that are among ``sent``."""
    from epw_msgs_py.storage.reader import open_bag

    out: dict[str, list[tuple[int, bytes]]] = {t: [] for t in sent}
    with open_bag(bag) as b:
        for topic, lt, data in b.messages([t for t in sent if t in b.topics]):
            if bytes(data) in sent[topic]:
                out[topic].append((lt, bytes(data)))
    return out


def _recorder_meta(bag: Path) -> dict[str, str]:
    from epw_msgs_py.runtime.recorder import METADATA_NAME
    from epw_msgs_py.storage.reader import open_bag

    with open_bag(bag) as b:
        for mf in b._mcaps:
            for name, meta in mf.info.metadata:
                if name == METADATA_NAME:
                    return dict(meta)
    return {}


def _final_diagnostics(bag: Path) -> dict[str, dict[str, str]]:
    """The last /diagnostics status of every node in the bag (name -> key -> value)."""
    from epw_msgs_py.storage.reader import open_bag

    out: dict[str, dict[str, str]] = {}
    try:
        with open_bag(bag) as b:
            if c.DIAGNOSTICS not in b.topics:
                return out
            for _t, _lt, msg in b.decoded([c.DIAGNOSTICS]):
                for s in msg.status:
                    out[s.name] = {"message": s.message,
                                   **{kv.key: kv.value for kv in s.values}}
    except Exception:  # noqa: BLE001 (a figure, not a verdict)
        pass
    return out


def _log_rejections(text: str) -> int:
    """Rejections a node logged: throttled lines plus their '+N more' (a lower bound)."""
    n = 0
    for ln in text.splitlines():
        if "rejected" in ln or "refused" in ln or "ignored" in ln:
            m = re.search(r"\(\+(\d+) more since the last report\)", ln)
            n += 1 + (int(m.group(1)) if m else 0)
    return n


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
        try:
            if self.watcher is not None:
                self.watcher.destroy_node()
            self.node.destroy_node()
        finally:
            self.ctx.try_shutdown()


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
    publishes on ``/epw/recorder/progress`` at most (the flood's pacing; 0: off)."""
    logs = d / "logs"
    pubs = {t: out.publisher(t) for t in topics}
    parts = recorder == "parts"
    params: dict[str, dict[str, object]] = {
        "plant": {"wait_for_subscribers": 1, "recorder_window": pace}} if parts else {}
    sil = SilRun(SilConfig(scenario=scn, bag=d / "bag", recorder=recorder, params=params),
                 logs, sil_env(logs, domain), python=PY, start_plant=False)
    deadline = time.monotonic() + 90
    try:
        if parts:
            sil.start_plant()
        while any(p.get_subscription_count() < 1 for p in pubs.values()):
            if time.monotonic() > deadline:
                raise RuntimeError("the outside node's publishers were not matched: "
                                   + ", ".join(t for t, p in pubs.items()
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


def _kill(sil: SilRun, name: str) -> float:
    sil.procs[name].send_signal(signal.SIGKILL)
    return time.time()


# --- 1. real-time controller kill ---------------------------------------------------------
def f_rt_controller_kill(d: Path, quick: bool) -> dict[str, Any]:
    scn = _scenario(d, "{}\n")  # the paper scenario as it is
    n = _n_of(scn)
    fig: dict[str, Any] = {"n": n, "command_timeout": 0.05, "recorder": "parts"}
    with _start(d, scn, realtime=True) as sil:
        _until(lambda: "first step" in sil.log("plant"), 90, "the plant did not start")
        # real time starts at the first step (sample 0's commands in): sample 1 is due then,
        # so simulated time is Ts + the wall time since that log line (rtf 1)
        t_first = drill.first_log_time(sil.log("plant"), "first step")
        if t_first is None:
            raise RuntimeError("no wall time on the plant's 'first step' line")
        time.sleep(max(0.0, t_first + 7.0 - TS / NS - time.time()))
        sil.procs["controller"].send_signal(signal.SIGKILL)
        fig["kill_t"] = time.time() - t_first + TS / NS
        fig["exit"] = _end(sil)
        dr = fig["drive"] = _drive(sil)
        fig["merge"] = _merge_figures(sil)
        fig["logs_traceback"] = _tracebacks(sil)
        m = re.search(r"command timeout ([0-9.eE+-]+) s", sil.log("plant"))
        if m:
            fig["command_timeout"] = float(m.group(1))
    fig["max_gap_before_kill_s"] = dr.get("max_command_gap_s")
    stamps, ws = _bag_stamps(d / "bag")
    wheels, _ = _wheels(ws[c.WHEEL_STATES])
    fig["wheel_states"] = len(wheels)
    fig["lost"] = drill.lost_by_topic(stamps, drill.PLANT_SAMPLE_TOPICS, n, TS)
    cmds = stamps.get(c.DRIVE_COMMAND, [])  # (the commands the plant received)
    fig["last_command_t"] = max(cmds) * 1e-9 if cmds else None
    fig.update(drill.stop_figures(wheels, fig["kill_t"], dr.get("held_t")))
    return fig


# --- 2. rogue 1e9 V -------------------------------------------------------------------------
def _rogue_command(kind: str, k: int, genuine: bytes | None, rng: random.Random) -> bytes:
    """A rogue drive command with 1e9 V for sample k: ``untagged`` (tags 0), ``forged``
    (random 48-bit tags, as the commander's look), ``half_genuine`` (the right half of the
    commander's latest command, tag and all, the left half 1e9 V with a forged tag: the plant
    must refuse the whole message)."""
    if kind == "half_genuine" and genuine is not None:
        stamp, v_d, v_q, tags = codec.decode_drive_command(genuine)
        return codec.drive_command(stamp, (v_d[0], 0.0), (v_q[0], 1e9),
                                   (tags[0], float(rng.getrandbits(48))))
    tags = (0.0, 0.0) if kind == "untagged" else (float(rng.getrandbits(48)),
                                                   float(rng.getrandbits(48)))
    return codec.drive_command(k * TS, (0.0, 0.0), (1e9, 1e9), tags)


def f_rogue_1e9V(d: Path, quick: bool) -> dict[str, Any]:
    scn = _scenario(d, "duration: 2.0\n" if quick else "{}\n")
    n = _n_of(scn)
    fig: dict[str, Any] = {"n": n, "recorder": "parts"}
    domain = next_domain()
    rogue = Outsider(domain, "rogue")
    rng = random.Random(7)
    sent: set[bytes] = set()
    kinds: dict[str, int] = {}
    genuine: list[bytes] = []
    count = 0
    try:
        rogue.follow()
        rogue.subscribe(  # the commander's commands (not the rogue's own)
            c.TOPICS[c.DRIVE_COMMAND],
            lambda data: None if data in sent else genuine.append(data))
        sil, pubs = _start_with(d, scn, rogue, domain, [c.DRIVE_COMMAND])
        pub = pubs[c.DRIVE_COMMAND]
        with sil:
            plant = sil.procs["plant"]
            deadline = time.monotonic() + 180
            next_t = 0.0
            while plant.poll() is None and time.monotonic() < deadline:
                rogue.spin(0.001)
                k = rogue.k()
                if k < 1 or k > n - 100 or time.monotonic() < next_t:
                    continue
                next_t = time.monotonic() + 0.003
                kind = ("untagged", "forged", "half_genuine")[count % 3]
                if kind == "half_genuine" and not genuine:
                    kind = "forged"
                data = _rogue_command(kind, k, genuine[-1] if genuine else None, rng)
                del genuine[:-1]
                pub.publish(data)
                # (DDS pads a payload to a multiple of 4 bytes)
                sent.update((data, data + b"\0" * (-len(data) % 4)))
                kinds[kind] = kinds.get(kind, 0) + 1
                count += 1
            fig["exit"] = _end(sil)
            fig["drive"] = _drive(sil)
            fig["merge"] = _merge_figures(sil)
            fig["logs_traceback"] = _tracebacks(sil)
    finally:
        rogue.close()
    fig["sent"] = count
    fig["kinds"] = kinds
    bag = d / "bag"
    plant_diag = _final_diagnostics(bag).get("epw_plant", {})
    fig["diagnostics_refused"] = int(plant_diag["refused_commands"]) \
        if "refused_commands" in plant_diag else None
    got = _in_bag(bag, {c.DRIVE_COMMAND: sent})[c.DRIVE_COMMAND]
    fig["forged_in_bag"] = len(got)
    # the plant logs a command at its current sample: on the grid, never before the stamp
    # the rogue read off the plant's state
    fig["forged_logged_before_stamp"] = sum(
        1 for lt, data in got if lt % TS or lt < codec.stamp_ns(data))
    stamps, ws = _bag_stamps(bag, {c.DRIVE_COMMAND: sent})
    fig["lost"] = drill.lost_by_topic(stamps, drill.SAMPLE_TOPICS, n, TS)
    wheels, problems = _wheels(ws[c.WHEEL_STATES])
    fig.update(_compare_offline(scn, wheels, problems))
    return fig


# --- 3. negative / huge stamps ---------------------------------------------------------------
def _payloads_at(stamp: int) -> dict[str, bytes]:
    """One plausible message of every stamped contract topic, stamped ``stamp`` (ns)."""
    z2 = (0.0, 0.0)
    out = SimpleNamespace(wheel_angle=z2, wheel_speed=z2, wheel_torque=z2, rotor_angle=z2,
                          rotor_speed=z2, cem=z2, i_d=z2, i_q=z2, pose=(0.0, 0.0, 0.0),
                          speed=0.0, yaw_rate=0.0, grade=0.0)
    p = dict(zip(codec.PLANT_PAYLOAD_TOPICS, codec.plant_payloads(out, stamp)))
    applied = SimpleNamespace(v_d=z2, v_q=z2, magnitude=z2)
    p.update(zip(codec.VOLTAGE_PAYLOAD_TOPICS, codec.voltage_payloads(applied, stamp)))
    cmd = SimpleNamespace(v_d=z2, v_q=z2, sigma=z2)
    p.update(zip(codec.COMMAND_PAYLOAD_TOPICS, codec.command_payloads(cmd, stamp)))
    ref = (z2, z2, z2)
    p.update(zip(codec.REFERENCE_PAYLOAD_TOPICS,
                 codec.reference_payloads(ref, ref, stamp, TS, 0.0, 0.0, 0.0)))
    p[c.CMD_VEL] = codec.twist_stamped(stamp, 0.0, 0.0)
    return p


def _stamp_fault(d: Path, quick: bool, stamp: int) -> dict[str, Any]:
    # about the recorder process (its bag's duration, its anomaly counts): recorder "node",
    # which takes every topic off the graph, the outside node's messages too
    scn = _scenario(d, "duration: 2.0\n")
    n = _n_of(scn)
    fig: dict[str, Any] = {"n": n, "scenario_duration_s": 2.0, "stamp_ns": stamp,
                           "recorder": "node"}
    domain = next_domain()
    out = Outsider(domain, "bad_stamps")
    payloads = _payloads_at(stamp)
    try:
        out.follow()
        sil, pubs = _start_with(d, scn, out, domain, list(payloads), recorder="node")
        with sil:
            deadline = time.monotonic() + 120
            # mid-run if the outside node follows the run that far, else right after the
            # plant's end: the recorder takes messages until it is stopped either way
            while (out.k() < 300 and sil.procs["plant"].poll() is None
                   and time.monotonic() < deadline):
                out.spin(0.002)
            if out.k() < 300 and sil.procs["plant"].poll() is None:
                raise RuntimeError("the outside node saw no sample 300")
            for t, data in payloads.items():
                out.sent(data)
                pubs[t].publish(data)
            fig["sent_at_k"] = out.k()
            while sil.procs["plant"].poll() is None and time.monotonic() < deadline:
                out.spin(0.01)
            fig["exit"] = _end(sil)
            fig["drive"] = dr = _drive(sil)
            fig["fault"] = dr.get("fault")
            fig["logs_traceback"] = _tracebacks(sil)
            rec_log = sil.log("recorder")
    finally:
        out.close()
    fig["sent_topics"] = sorted(payloads)
    fig["recorder_log_anomalies"] = next(
        (ln.split("anomalies: ", 1)[1] for ln in rec_log.splitlines() if "anomalies: " in ln), None)
    from epw_msgs_py.errors import BagError
    from epw_msgs_py.runtime.recorder import read_stamp
    from epw_msgs_py.storage.reader import open_bag

    bag = d / "bag"
    try:
        with open_bag(bag) as b:
            fig["bag_duration_s"] = b.duration_ns * 1e-9
            fig["recorded_topics"] = sorted({t for t, _lt, data in b.messages()
                                             if read_stamp(data) == stamp})
        fig["bag_finished"] = (bag / "metadata.yaml").is_file()
    except (BagError, OSError) as err:
        fig["bag_finished"] = False
        fig["bag_error"] = str(err)
    if fig["bag_finished"]:
        meta = _recorder_meta(bag)
        fig["anomalies_total"] = int(meta.get("anomalies", "0"))
        fig["anomalies_by_topic"] = json.loads(meta.get("anomalies_by_topic", "{}"))
        stamps, _ = _bag_stamps(bag, {t: {p} for t, p in payloads.items()})
        who = [k for k, v in fig["exit"].items() if v == 0 or k == "plant"]
        fig["lost"] = drill.lost_by_topic(
            stamps, [t for w in who for t in drill.PUBLISHED_BY.get(w, ())], n, TS)
    return fig


def f_negative_stamp(d: Path, quick: bool) -> dict[str, Any]:
    return _stamp_fault(d, quick, -NS)


def f_huge_stamp(d: Path, quick: bool) -> dict[str, Any]:
    return _stamp_fault(d, quick, HUGE_NS)


# --- 4. a publisher-only outsider ------------------------------------------------------------
def _timed_run(d: Path, scn: Path, topics: tuple[str, ...] = ()) -> dict[str, Any]:
    logs = d / "logs"
    domain = next_domain()
    out = Outsider(domain, "publisher_only") if topics else None
    res: dict[str, Any] = {}
    try:
        if out is not None:
            for t in topics:
                out.publisher(t)
            for _ in range(50):
                out.spin(0.01)
        t0 = time.monotonic()
        with SilRun(SilConfig(scenario=scn, bag=d / "bag"), logs, sil_env(logs, domain),
                    python=PY) as sil:
            plant = sil.procs["plant"]
            t_start = None
            while plant.poll() is None and time.monotonic() < t0 + 180:
                if out is not None:
                    out.spin(0.01)
                else:
                    time.sleep(0.01)
                if t_start is None and "step 0" in sil.log("plant"):
                    t_start = time.monotonic() - t0
            res["exit"] = _end(sil)
            res["wall_s"] = time.monotonic() - t0
            res["start_s"] = t_start
            log = sil.log("plant")
            res["startup_timeout"] = "start-up: still missing" in log
            res["logs_traceback"] = _tracebacks(sil)
    finally:
        if out is not None:
            out.close()
    return res


def _publisher_only(d: Path, topics: tuple[str, ...]) -> dict[str, Any]:
    scn = _scenario(d, "duration: 2.0\n")
    ref = _timed_run(d / "reference", scn)
    fig = _timed_run(d / "with_publisher", scn, topics)
    fig["publishes"] = list(topics)
    fig["reference_wall_s"] = ref["wall_s"]
    fig["reference_exit"] = ref["exit"]
    fig["started"] = fig.get("start_s") is not None
    n = _n_of(scn)
    stamps, _ = _bag_stamps(d / "with_publisher" / "bag")
    fig["lost"] = drill.lost_by_topic(stamps, drill.SAMPLE_TOPICS, n, TS)
    fig["drive"] = json.loads((d / "with_publisher" / "logs" / "plant_timing.json").read_text()
                              )["drive"] if (d / "with_publisher" / "logs" /
                                             "plant_timing.json").exists() else {}
    return fig


def f_publisher_only(d: Path, quick: bool) -> dict[str, Any]:
    return _publisher_only(d, (c.DRIVE_COMMAND,))


def f_publisher_only_wheel_states(d: Path, quick: bool) -> dict[str, Any]:
    # (the name is the old one: /epw/drive/state is now the controller's input, and
    # /epw/wheel_states a view)
    return _publisher_only(d, (c.DRIVE_STATE, c.WHEEL_STATES))


# --- 5. lockstep kills -----------------------------------------------------------------------
def _lockstep_kill(d: Path, who: str) -> dict[str, Any]:
    scn = _scenario(d, "duration: 3.0\n")
    n = _n_of(scn)
    # a killed recorder is not a lockstep peer; until its DDS lease ends (20 s) writing to it
    # slows every publisher, so the peers get the default peer_timeout there
    peer = 5.0 if who == "recorder" else 2.0
    params = {"plant": {"peer_timeout": peer, "recorder_timeout": 2.0}}
    # the recorder kill is about the recorder process: recorder "node" (with "parts" there
    # is none); the others run the default, each node writing its bag part
    recorder = "node" if who == "recorder" else "parts"
    fig: dict[str, Any] = {"n": n, "killed": who, "peer_timeout": peer, "recorder_timeout": 2.0,
                           "recorder": recorder}
    with _start(d, scn, params=params, recorder=recorder) as sil:
        _until(lambda: "first step" in sil.log("plant"), 90, "the plant did not start")
        time.sleep(0.3)
        t_kill = _kill(sil, who)
        fig["exit"] = _end(sil, timeout=120)
        dr = fig["drive"] = _drive(sil)
        fig["merge"] = _merge_figures(sil)
        log = sil.log("plant")
        fig["logs_traceback"] = _tracebacks(sil)
    marker = "recorder stalled" if who == "recorder" else "SAFE STOP"
    t_det = drill.first_log_time(log, marker)
    fig["detect_s"] = None if t_det is None else t_det - t_kill
    fig["stalled_logged"] = "recorder stalled" in log
    fig["done_all"] = f"done: {n + 1} samples" in log
    if who == "controller":
        fig["named_in_log"] = "lockstep: no command for t=" in log and "controller" in log
    elif who == "trajectory":
        fig["named_in_log"] = "reference node lost" in log
    stamps, _ = _bag_stamps(d / "bag", tolerant=who == "recorder")
    if who == "recorder":
        fig["lost"] = drill.lost_by_topic(stamps, drill.SAMPLE_TOPICS, n, TS)
    else:
        # (the controller has no input once the reference node is gone)
        dead = {who, "controller"}
        fig["lost"] = drill.lost_by_topic(stamps, [t for w, ts in drill.PUBLISHED_BY.items()
                                                   if w not in dead for t in ts], n, TS)
        fig["not_produced_after_kill"] = drill.lost_by_topic(
            stamps, [t for w in sorted(dead) for t in drill.PUBLISHED_BY[w]], n, TS)
    fig["unwatched"] = dr.get("unwatched")
    return fig


def f_lockstep_controller_kill(d: Path, quick: bool) -> dict[str, Any]:
    return _lockstep_kill(d, "controller")


def f_lockstep_trajectory_kill(d: Path, quick: bool) -> dict[str, Any]:
    return _lockstep_kill(d, "trajectory")


def f_lockstep_recorder_kill(d: Path, quick: bool) -> dict[str, Any]:
    return _lockstep_kill(d, "recorder")


# --- 6. controller restart -------------------------------------------------------------------
def f_controller_restart(d: Path, quick: bool) -> dict[str, Any]:
    scn = _scenario(d, "duration: 2.0\n")
    n = _n_of(scn)
    fig: dict[str, Any] = {"n": n, "peer_timeout": 5.0, "recorder": "parts"}
    with _start(d, scn) as sil:
        _until(lambda: "first step" in sil.log("plant"), 90, "the plant did not start")
        time.sleep(0.3)
        t = time.monotonic()
        sil.procs["controller"].send_signal(signal.SIGKILL)
        sil.procs["controller"].wait()
        sil.restart("controller")
        fig["restarted_after_s"] = time.monotonic() - t
        fig["exit"] = _end(sil)
        fig["drive"] = _drive(sil)
        fig["merge"] = _merge_figures(sil)
        fig["logs_traceback"] = _tracebacks(sil)
    stamps, ws = _bag_stamps(d / "bag")
    fig["lost"] = drill.lost_by_topic(stamps, drill.SAMPLE_TOPICS, n, TS)
    wheels, problems = _wheels(ws[c.WHEEL_STATES])
    fig.update(_compare_offline(scn, wheels, problems))
    return fig


# --- 7. SIGTERM to the launcher --------------------------------------------------------------
def _mentioning(texts: list[str]) -> list[int]:
    """PIDs of processes whose command line contains one of ``texts`` (from /proc)."""
    out = []
    for p in Path("/proc").iterdir():
        if p.name.isdigit() and int(p.name) != os.getpid():
            try:
                cmd = (p / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            except OSError:
                continue
            if any(t in cmd for t in texts):
                out.append(int(p.name))
    return out


def _launcher(d: Path, args: list[str], stderr: Any) -> subprocess.Popen[bytes]:
    env = dict(os.environ, TMPDIR=str(d), ROS_DOMAIN_ID=str(next_domain()))
    return subprocess.Popen([str(ROOT / "scripts" / "run_sil.sh"), *args], env=env, cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=stderr)


def f_sigterm_launcher(d: Path, quick: bool) -> dict[str, Any]:
    scn = _scenario(d, "duration: 60.0\n")
    bag = d / "bag"
    err_file = d / "launcher_stderr.txt"
    fig: dict[str, Any] = {}
    with open(err_file, "wb") as err_out:
        p = _launcher(d, ["--out", str(bag), "--scenario", str(scn)], err_out)
        try:
            deadline = time.monotonic() + 90
            while not _recording(err_file, bag, 50_000):
                if p.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError("the run did not get going: "
                                       + err_file.read_text()[-500:])
                time.sleep(0.05)
            time.sleep(1.0)
            t_term = time.monotonic()
            p.send_signal(signal.SIGTERM)
            p.wait(timeout=60)
            fig["exit_after_s"] = time.monotonic() - t_term
        finally:
            if p.poll() is None:
                p.kill()
                p.wait()
    fig["launcher_exit"] = p.returncode
    err = err_file.read_text()
    fig["stderr_tail"] = err[-600:]
    pids_line = next((ln for ln in err.splitlines() if ln.startswith("run_sil: pids ")), "")
    pids = {nm: int(pid) for nm, pid in re.findall(r"(\w+)=(\d+)", pids_line)}
    fig["pids"] = pids
    m = re.search(r"logs in (\S+)", err)
    texts = [str(bag)] + ([m.group(1)] if m else [])
    # the launcher merged the parts into the bag and removed them (its run folder stays)
    fig["parts_left"] = sorted(str(q) for q in Path(m.group(1)).glob("parts/*")) if m else None

    def left() -> list[str]:
        alive = [f"{nm} {pid}" for nm, pid in pids.items() if Path(f"/proc/{pid}").exists()
                 and _mentioning_pid(pid, texts)]
        return alive + [f"pid {q}" for q in _mentioning(texts)
                        if q not in pids.values()]

    while left() and time.monotonic() < t_term + 15:
        time.sleep(0.2)
    fig["left_after_15s"] = left()
    fig["gone_after_s"] = time.monotonic() - t_term
    from epw_msgs_py.storage.reader import open_bag

    try:
        with open_bag(bag) as b:
            fig["bag_messages"] = b.message_count
            fig["wheel_states"] = b.topics[c.WHEEL_STATES].message_count
        fig["bag_finished"] = (bag / "metadata.yaml").is_file()
    except Exception as err:  # noqa: BLE001
        fig["bag_finished"] = False
        fig["bag_error"] = str(err)
    logs = bag / "logs"
    fig["logs_traceback"] = [f.stem for f in logs.glob("*.log")
                             if "Traceback" in f.read_text(errors="replace")]
    return fig


def _recording(err_file: Path, bag: Path, size: int) -> bool:
    """True once the run's recording holds more than ``size`` bytes: the bag part of a node
    (recorder "parts", in the run folder the launcher names on stderr) or the bag itself
    (recorder "node")."""
    m = re.search(r"logs in (\S+)", err_file.read_text(errors="replace"))
    files = list(bag.glob("*.mcap")) + (list(Path(m.group(1)).glob("parts/*/*.mcap"))
                                        if m else [])
    for f in files:
        try:
            if f.stat().st_size > size:
                return True
        except OSError:  # (merged and removed meanwhile)
            continue
    return False


def _mentioning_pid(pid: int, texts: list[str]) -> bool:
    try:
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(
            errors="replace")
    except OSError:
        return False
    return "epw_" in cmd or any(t in cmd for t in texts)


# --- 8. start-up failures --------------------------------------------------------------------
def f_startup_failure(d: Path, quick: bool) -> dict[str, Any]:
    cases: dict[str, Any] = {}
    bad = _scenario(d / "bad_key", "durration: 0.5\n")
    ok = _scenario(d / "inertia", "duration: 0.5\n")
    runs = {
        "bad_key": (["--scenario", str(bad), "--out", str(d / "bad_key" / "bag")],
                    r"run_sil: error: \w+ exited with code 2: epw_\w+: error: parameter "
                    r"scenario=.*unknown key 'durration'", d / "bad_key" / "bag"),
        "inertia_-1": (["--scenario", str(ok), "--inertia-scale", "-1", "--out",
                        str(d / "inertia" / "bag")],
                       r"run_sil: error: plant exited with code 2: epw_plant: error: parameter "
                       r"plant.inertia_scale=-1.0: must be a number in \[0.01, 100\]",
                       d / "inertia" / "bag"),
    }
    for name, (args, pattern, bag) in runs.items():
        t0 = time.monotonic()
        p = _launcher(bag.parent, args, subprocess.PIPE)
        _, err_b = p.communicate(timeout=120)
        err = err_b.decode(errors="replace")
        (bag.parent / "launcher_stderr.txt").write_text(err)
        cases[name] = {"exit": p.returncode, "wall_s": time.monotonic() - t0,
                       "error_line": re.search(pattern, err) is not None,
                       "bag_left": bag.exists(), "stderr_tail": err[-400:]}
    return {"cases": cases}


# --- 9. command line -------------------------------------------------------------------------
def f_cli(d: Path, quick: bool) -> dict[str, Any]:
    d.mkdir(parents=True, exist_ok=True)
    env = sil_env(d, next_domain())

    def run(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([PY, "-m", "epw_plant", *args], env=env, cwd=d,
                              capture_output=True, text=True, timeout=120)

    h = run("--help")
    t = run("--ros-args", "-p", "params.Rs:=2.7")
    p = run("--ros-args", "--params-file", "/nonexistent.yaml")
    return {"cases": {
        "help": {"exit": h.returncode, "lists_R_s": "  params.R_s [ohm]" in h.stdout},
        "typo": {"exit": t.returncode, "names_R_s": "did you mean params.R_s?" in t.stderr,
                 "stderr": t.stderr.strip()},
        "params_file": {"exit": p.returncode, "lines": len(p.stderr.strip().splitlines()),
                        "stderr": p.stderr.strip()},
    }}


# --- 10. hostile flood -----------------------------------------------------------------------
FAMILIES = {
    "commands": (c.DRIVE_COMMAND,),
    "operator": (c.STEERING_ANGLE, c.CMD_VEL),
    "controller_inputs": (c.DRIVE_STATE, c.WHEEL_REFERENCE),  # what the controller takes
    "clock": (c.CLOCK,),
}
assert tuple(FAMILIES) == drill.FLOOD_FAMILIES


def _bad_nsec(data: bytes) -> bytes:
    return data[:8] + struct.pack("<I", 1_500_000_000) + data[12:]


def _garbage(rng: random.Random, fixed: bool = False) -> bytes:
    # (the first bytes are no CDR encapsulation, so no decoder can take it for a message;
    # Fast DDS refuses to send more than a fixed-size type's 12 bytes: at most 12 for those)
    return b"\xff\x7f" + rng.randbytes(rng.randint(0, 10 if fixed else 120))


class Hostile:
    """Makes the hostile messages: kinds per topic, in rotation."""

    def __init__(self, seed: int = 1, forged: bool = False, clock_jumps: bool = True,
                 n: int = 0) -> None:
        self.rng = random.Random(seed)
        self.n = n  # the run's last sample: a /clock on the grid in 0..n Ts is a genuine one
        self.clock_jumps = clock_jumps
        self.i: dict[str, int] = {}
        self.forged = forged
        self.kinds: dict[str, dict[str, int]] = {}
        self.genuine: dict[str, bytes] = {}  # the latest SIL message seen per topic

    def _pick(self, topic: str, kinds: list[str]) -> str:
        i = self.i[topic] = self.i.get(topic, -1) + 1
        kind = kinds[i % len(kinds)]
        per = self.kinds.setdefault(topic, {})
        per[kind] = per.get(kind, 0) + 1
        return kind

    def make(self, topic: str, k: int) -> tuple[bytes, bool]:
        """(payload, excludable): excludable False for a verbatim replay of a SIL message."""
        now = k * TS
        rng = self.rng
        if self.forged:
            return self._forged(topic, k)
        stamps = {"stale": now - 200 * TS, "future": now + 5000 * TS, "negative": -NS,
                  "huge_stamp": HUGE_NS, "off_grid": now + 123}
        common = ["truncated", "garbage", "bad_nsec", *stamps]
        if topic in c.COMMAND_TOPICS:
            kind = self._pick(topic, ["nan", "inf", "huge", "forged_tag", "one_bad_tag",
                                      "old_protocol", "wrong_names", "vector3", "replay",
                                      *common])
            genuine = self.genuine.get(topic)
            if kind == "replay" and genuine is not None:
                return genuine, False
            tags = (float(rng.getrandbits(48)), float(rng.getrandbits(48)))
            base = codec.drive_command(stamps.get(kind, now), (1.0, 1.0), (2.0, 2.0), tags)
            if kind == "one_bad_tag" and genuine is not None:
                # the commander's own message, the left motor's tag forged: refused whole
                st, v_d, v_q, (tag_r, _tag_l) = codec.decode_drive_command(genuine)
                return codec.drive_command(st, v_d, v_q, (tag_r, tags[1])), True
            return {
                "nan": codec.drive_command(now, (math.nan, 0.0), (0.0, math.nan), tags),
                "inf": codec.drive_command(now, (math.inf, 0.0), (-math.inf, 0.0), tags),
                "huge": codec.drive_command(now, (0.0, 0.0), (1e9, 1e9), tags),
                "old_protocol": self._joint_state(now, list(c.MOTOR_JOINTS), "epw_drive/1",
                                                  (0.0, 1e9, 0.0, 1e9, *tags)),
                "wrong_names": self._joint_state(now, ["left_motor", "front_motor"],
                                                 c.PROTOCOL, (0.0, 1e9, 0.0, 1e9, *tags)),
                "vector3": codec.vector3_stamped(now, 0.0, 1e9),  # (epw_drive/1's shape)
                "truncated": base[:17], "garbage": _garbage(rng), "bad_nsec": _bad_nsec(base),
            }.get(kind, base), True
        if topic == c.STEERING_ANGLE:
            kind = self._pick(topic, ["nan", "inf", "-inf", "huge", "out_of_range",
                                      "truncated", "garbage"])
            return {"nan": codec.float64(math.nan), "inf": codec.float64(math.inf),
                    "-inf": codec.float64(-math.inf), "huge": codec.float64(1e308),
                    # (truncated to 6 bytes: DDS pads a payload to a multiple of 4, and 9
                    # bytes padded to 12 are a valid Float64, 3e-312 rad: a plausible
                    # operator input, which takes over the steering)
                    "out_of_range": codec.float64(9.0), "truncated": codec.float64(0.1)[:6],
                    "garbage": _garbage(rng, fixed=True)}[kind], True
        if topic == c.CMD_VEL:
            kind = self._pick(topic, ["nan", "inf", "huge", *common])
            base = codec.twist_stamped(stamps.get(kind, now), 0.5, 0.1)
            return {"nan": codec.twist_stamped(now, math.nan, 0.0),
                    "inf": codec.twist_stamped(now, 0.0, math.inf),
                    "huge": codec.twist_stamped(now, 1e9, 1e9), "truncated": base[:15],
                    "garbage": _garbage(rng), "bad_nsec": _bad_nsec(base)}.get(kind, base), True
        if topic == c.CLOCK:
            kind = self._pick(topic, common if self.clock_jumps else [
                k for k in common if k not in ("future", "huge_stamp")])
            st = stamps.get(kind, now)
            base = codec.clock(st)
            # a stale or future /clock on the grid within the run has the very bytes of the
            # plant's own for that sample: not told apart (not excludable)
            genuine = kind in stamps and st % TS == 0 and 0 <= st <= self.n * TS
            # (truncated to 7 bytes: 10 padded to 12 are a valid /clock, on the grid and
            # genuine at every full second)
            return {"truncated": base[:7], "garbage": _garbage(rng, fixed=True),
                    "bad_nsec": _bad_nsec(base)}.get(kind, base), not genuine
        # controller inputs
        kind = self._pick(topic, ["nan", "inf", "huge", "wrong_names", "old_protocol",
                                  *common])
        st = stamps.get(kind, now)
        val = {"nan": math.nan, "inf": math.inf, "huge": 1e300}.get(kind, 0.5)
        if topic == c.DRIVE_STATE:
            if kind == "wrong_names":  # (the shape of /epw/wheel_states)
                return self._joint_state(now, ["front_wheel", "back_wheel"], c.PROTOCOL,
                                         (0.0,) * 6), True
            if kind == "old_protocol":
                return self._joint_state(now, list(c.STATE_JOINTS), "epw_drive/1",
                                         (0.5,) * 12), True
            base = _plant_like(st, val)[c.DRIVE_STATE]
        else:  # the reference
            if kind in ("wrong_names", "old_protocol"):
                return self._trajectory(now + 20 * TS), True
            r = ((val, val), (val, val), (val, val))
            base = codec.reference_payloads(r, r, st, TS, 0.0, 0.0, 0.0)[0]
        return {"truncated": base[:20], "garbage": _garbage(rng),
                "bad_nsec": _bad_nsec(base)}.get(kind, base), True

    def _forged(self, topic: str, k: int) -> tuple[bytes, bool]:
        """Plausible values stamped a few samples ahead (inside the controller's window)."""
        kind = self._pick(topic, ["ahead"])
        del kind
        ahead = (k + self.rng.randint(2, 6)) * TS
        if topic == c.CLOCK:  # (the very bytes of a later genuine /clock: not excludable)
            return codec.clock((k + self.rng.randint(3, 8)) * TS), False
        if topic == c.WHEEL_REFERENCE:  # past the trajectory node's lead (25 samples)
            r = ((1.0, 1.0), (2.0, 2.0), (0.0, 0.0))
            return codec.reference_payloads(r, r, (k + 40) * TS, TS, 0.0, 0.0, 0.0)[0], True
        return _plant_like(ahead, 0.5)[topic], True

    def _joint_state(self, stamp: int, names: list[str], frame: str,
                     values: tuple[float, ...]) -> bytes:
        """A JointState: ``values`` = positions, velocities, efforts (one per name each)."""
        from rclpy.serialization import serialize_message
        from sensor_msgs.msg import JointState

        n = len(names)
        m = JointState(name=names, position=list(values[:n]), velocity=list(values[n:2 * n]),
                       effort=list(values[2 * n:3 * n]))
        m.header.frame_id = frame
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp, NS)
        return serialize_message(m)

    def _trajectory(self, stamp: int) -> bytes:
        from rclpy.serialization import serialize_message
        from trajectory_msgs.msg import JointTrajectory

        m = JointTrajectory(joint_names=["front_wheel", "back_wheel"])
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp, NS)
        return serialize_message(m)


def _plant_like(stamp: int, v: float) -> dict[str, bytes]:
    p2 = (v, v)
    out = SimpleNamespace(wheel_angle=p2, wheel_speed=p2, wheel_torque=p2, rotor_angle=p2,
                          rotor_speed=p2, cem=p2, i_d=p2, i_q=p2, pose=(0.0, 0.0, 0.0),
                          speed=0.0, yaw_rate=0.0, grade=0.0)
    return dict(zip(codec.PLANT_PAYLOAD_TOPICS, codec.plant_payloads(out, stamp)))


def _flood(d: Path, quick: bool, forged: bool, clock_jumps: bool = True,
           recorder: str = "parts") -> dict[str, Any]:
    """``recorder="parts"`` (the SIL's default): the bag holds the hostile commands and
    operator inputs the nodes received (their input logs) and none of the rest;
    ``"node"``: the recorder process takes everything and counts its anomalies."""
    # (recorder "node": the recorder's window paces the plant, not the flooder, and the
    # plant ran at about 530 steps/s under the flood here: a longer run for the same count)
    duration = 3.0 if forged else 5.0 if recorder == "parts" else 10.0
    scn = _scenario(d, f"duration: {duration}\n")
    n = _n_of(scn)
    goal = 500 if forged else 10_500
    families = {"controller_inputs": FAMILIES["controller_inputs"], "clock": FAMILIES["clock"]} \
        if forged else FAMILIES
    fig: dict[str, Any] = {"n": n, "per_family_goal": 500 if forged else 10_000,
                           "families": list(families), "recorder": recorder,
                           "forged": forged}
    domain = next_domain()
    out = Outsider(domain, "hostile")
    gen = Hostile(forged=forged, clock_jumps=clock_jumps, n=n)
    exclude: dict[str, set[bytes]] = {}
    sent = dict.fromkeys(families, 0)
    sent_topic: dict[str, int] = {}
    rec_k = [-1]
    unsent: dict[str, int] = {}
    unsent_why: dict[str, str] = {}
    k_lo, k_hi = 100, n - 250
    try:
        out.follow()
        if recorder == "node":  # (parts: the outside node publishes the progress itself)
            out.subscribe(c.topic(c.RECORDER_PROGRESS), lambda data: rec_k.__setitem__(
                0, max(rec_k[0], codec.decode_clock(data) // TS)))
        for t in c.COMMAND_TOPICS:
            out.subscribe(c.TOPICS[t], lambda data, t=t: None if data in exclude.get(t, ())
                          else gen.genuine.__setitem__(t, data))
        # pacing: in lockstep the plant runs as fast as its loop closes, faster than this
        # Python flooder sends (about 4,000 messages/s): the recorder process' window paces
        # it (recorder "node"); without one (parts) the outside node takes the recorder's
        # part in the plant's back-pressure (recorder_window), its progress the sample whose
        # quota it has sent
        pace = None
        if recorder == "parts":
            spec = c.topic(c.RECORDER_PROGRESS)
            pace = out.node.create_publisher(spec.msg_class, spec.name, spec.qos)
        sil, pubs = _start_with(d, scn, out, domain, [t for ts in families.values() for t in ts],
                                recorder=recorder, pace=PACE_WINDOW if pace else 0)
        with sil:
            plant = sil.procs["plant"]
            deadline = time.monotonic() + 300
            t_first = t_last = None
            while plant.poll() is None and time.monotonic() < deadline:
                out.spin(0.0005)
                k = out.k()
                if k < k_lo or k > k_hi or recorder == "node" and k - rec_k[0] > 150:
                    if pace is not None and k >= 0:
                        pace.publish(codec.clock(k * TS))
                    continue
                quota = math.ceil(goal * (k - k_lo + 1) / (k_hi - k_lo + 1))
                for fam, topics in families.items():
                    burst = 0
                    while sent[fam] < quota and burst < 8:
                        t = topics[sent[fam] % len(topics)]
                        data, excl = gen.make(t, k)
                        try:
                            pubs[t].publish(data)
                        except Exception as err:  # noqa: BLE001 (the middleware refused it)
                            unsent[t] = unsent.get(t, 0) + 1
                            unsent_why.setdefault(t, str(err)[:120])
                            continue
                        if t == c.DRIVE_STATE:  # (the topic it follows the run by)
                            out.sent(data)
                        if excl:  # (DDS pads a payload to a multiple of 4 bytes)
                            exclude.setdefault(t, set()).update(
                                (data, data + b"\0" * (-len(data) % 4)))
                        sent[fam] += 1
                        sent_topic[t] = sent_topic.get(t, 0) + 1
                        burst += 1
                        t_last = time.monotonic()
                        t_first = t_first or t_last
                if pace is not None and all(sent[f] >= quota for f in families):
                    pace.publish(codec.clock(k * TS))  # sample k's quota is out
            fig["exit"] = _end(sil)
            fig["drive"] = _drive(sil)
            fig["merge"] = _merge_figures(sil)
            fig["logs_traceback"] = _tracebacks(sil)
            logs_text = {nm: sil.log(nm) for nm in ("plant", "trajectory", "controller")}
            timing = json.loads(sil.timing_file.read_text()) if sil.timing_file.exists() else {}
    finally:
        out.close()
    fig["sent_by_family"] = sent
    fig["sent_by_topic"] = sent_topic
    fig["refused_by_the_middleware"] = {"count": unsent, "error": unsent_why}
    fig["kinds_by_topic"] = gen.kinds
    span = (t_last - t_first) if t_first and t_last else 0.0
    fig["flood_wall_s"] = span
    fig["paced_by"] = "the outside node (recorder_window)" if recorder == "parts" else \
        "the recorder process"
    fig["rate_per_s"] = sum(sent.values()) / span if span > 0 else None
    fig["sil_steps_per_s"] = timing.get("steps_per_s")
    fig["logged_rejections"] = {nm: _log_rejections(t) for nm, t in logs_text.items()}
    bag = d / "bag"
    fig["diagnostics_final"] = {
        nm: {k: v for k, v in vals.items() if k.startswith("refused_") or k in (
            "message", "anomalies", "callback_errors")}
        for nm, vals in _final_diagnostics(bag).items()}
    # the hostile messages in the bag, per family (parts: only the logged inputs can be)
    hostile = _in_bag(bag, {t: exclude.get(t, set()) for ts in families.values() for t in ts})
    fig["hostile_in_bag"] = {fam: sum(len(hostile[t]) for t in ts)
                             for fam, ts in families.items()}
    meta = _recorder_meta(bag)
    fig["recorder_anomalies"] = int(meta.get("anomalies", "0"))
    fig["recorder_callback_errors"] = int(meta.get("callback_errors", "0"))
    by_topic = json.loads(meta.get("anomalies_by_topic", "{}"))
    fig["recorder_anomalies_by_family"] = {
        fam: sum(sum(by_topic.get(t, {}).values()) for t in ts) for fam, ts in families.items()}
    stamps, ws = _bag_stamps(bag, exclude)
    fig["lost"] = drill.lost_by_topic(stamps, drill.SAMPLE_TOPICS, n, TS)
    wheels, problems = _wheels(ws[c.WHEEL_STATES])
    fig.update(_compare_offline(scn, wheels, problems))
    return fig


def f_hostile_flood(d: Path, quick: bool) -> dict[str, Any]:
    return _flood(d, quick, forged=False)


def f_hostile_flood_recorder(d: Path, quick: bool) -> dict[str, Any]:
    return _flood(d, quick, forged=False, recorder="node")


def f_hostile_flood_no_clock_jumps(d: Path, quick: bool) -> dict[str, Any]:
    return _flood(d, quick, forged=False, clock_jumps=False)


def f_hostile_forged_inputs(d: Path, quick: bool) -> dict[str, Any]:
    return _flood(d, quick, forged=True)


def _graph_busy(domain: int, timeout: float = 20.0, settle: float = 1.5) -> list[str]:
    """The nodes of a SIL or of the drill on ``domain`` that are still there after up to
    ``timeout`` s (empty: the domain is free).  Looks ``settle`` s at least: a fresh
    participant needs that long to discover the others."""
    from rclpy.node import Node

    ctx = ros_context(domain)
    node = Node("fault_drill_graph", context=ctx)
    t0 = time.monotonic()
    try:
        while True:
            time.sleep(0.1)
            left = sorted(n for n in node.get_node_names() if n.startswith("epw_")
                          or n.split("_watcher")[0] in OUTSIDERS)
            waited = time.monotonic() - t0
            if waited >= settle and not left or waited >= timeout:
                return left
    finally:
        node.destroy_node()
        ctx.try_shutdown()


RUNNERS = {name[2:]: fn for name, fn in globals().items() if name.startswith("f_")}
assert set(RUNNERS) == set(drill.BY_NAME), set(RUNNERS) ^ set(drill.BY_NAME)


# --- main ------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", nargs="+", metavar="NAME", help="run only these faults")
    ap.add_argument("--out", type=Path, help="report folder (default: a new temp folder)")
    ap.add_argument("--quick", action="store_true", help="a subset that runs in ~1.5 min")
    ap.add_argument("--list", action="store_true", help="list the faults and expectations")
    args = ap.parse_args(argv)
    try:
        faults = drill.select(args.only, args.quick)
    except ValueError as err:
        ap.error(str(err))
    if args.list:
        for f in faults:
            print(f"{f.name}{' (quick)' if f.quick else ''}: {f.expectation}")
        return 0
    out = args.out or Path(tempfile.mkdtemp(prefix="epw_fault_drill_"))
    out.mkdir(parents=True, exist_ok=True)
    print(f"fault drill: {len(faults)} fault(s), report in {out}", file=sys.stderr, flush=True)
    shared = os.environ.get("ROS_DOMAIN_ID")
    if shared:
        print(f"fault drill: ROS_DOMAIN_ID={shared} is set: every fault runs on that domain; "
              "each waits until no SIL or drill node is left on it", file=sys.stderr,
              flush=True)
    t_all = time.monotonic()
    rows, raw = [], {}
    for f in faults:
        d = out / f.name
        if d.exists():
            import shutil

            shutil.rmtree(d)
        t0 = time.monotonic()
        try:
            busy = _graph_busy(int(shared)) if shared else []
            if busy:  # (another SIL on the user's domain would mix with this fault's)
                raise RuntimeError(f"ROS_DOMAIN_ID={shared} still holds the nodes {busy}: "
                                   "stop them or run the drill on a free domain")
            fig = RUNNERS[f.name](d, args.quick)
        except Exception as err:  # noqa: BLE001 (the drill goes on; the row says why)
            fig = {"error": f"{type(err).__name__}: {err}",
                   "traceback": traceback.format_exc()}
        fig["wall_s"] = fig.get("wall_s", time.monotonic() - t0)
        fig["drill_wall_s"] = time.monotonic() - t0
        row = drill.judge(f.name, fig)
        rows.append(row)
        raw[f.name] = {"expectation": f.expectation, "verdict": row.verdict,
                       "checks": [{"ok": ok, "check": t} for ok, t in row.checks],
                       "figures": fig}
        print(f"  {f.name}: {row.verdict} ({fig['drill_wall_s']:.1f} s)", file=sys.stderr,
              flush=True)
    total = time.monotonic() - t_all
    table = drill.format_table(rows)
    fails = drill.format_failures(rows)
    text = (table + f"\n\nDrill runtime: {total:.1f} s ({len(rows)} faults"
            + (", --quick" if args.quick else "") + ")\n"
            + (f"\nFailed checks:\n{fails}\n" if fails else ""))
    print(text)
    (out / "drill.md").write_text(text)
    (out / "drill.json").write_text(json.dumps(
        drill.jsonable({"runtime_s": total, "quick": args.quick, "faults": raw}), indent=1))
    print(f"report: {out / 'drill.md'}, raw figures: {out / 'drill.json'}", file=sys.stderr)
    return 0 if all(r.passed for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
