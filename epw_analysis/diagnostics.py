"""``/diagnostics`` summarised per node, and the recorder's metadata record.

:class:`DiagnosticsLog` keeps, per status name (node), the worst level, the level
transitions, the final key/values and the drive state / brake over log time; the recorder's
``epw_recorder`` MCAP metadata record (its anomaly counters) is read by
:func:`recorder_record`.
"""

from __future__ import annotations

import json
from typing import Any

from epw_bag.reader import Bag
from epw_msgs_py import contract as c
from epw_msgs_py.convert import deserialize

DIAGNOSTICS_TYPE = "diagnostic_msgs/msg/DiagnosticArray"
LEVEL_NAMES = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
TRACKED_KEYS = ("drive_state", "brake")
"""Diagnostic values kept over time (for the drive-state figure)."""
RECORDER_METADATA = "epw_recorder"
"""Name of the MCAP metadata record with a recorder's counters: the recorder's
``METADATA_NAME`` (epw_recorder.node, not imported: it pulls in the node runtime)."""


def level_name(level: int) -> str:
    """OK / WARN / ERROR / STALE, or the number of another level."""
    return LEVEL_NAMES.get(level, str(level))


class DiagnosticsLog:
    """Summary of diagnostic_msgs/DiagnosticArray messages per status name (node): message
    count, worst level, level transitions (the first status, then every change of level;
    at most ``max_transitions`` kept, the rest counted), the last message and key/values,
    and the changes of the :data:`TRACKED_KEYS` values (drive state, brake) over time.
    Times: log time and header stamp, s."""

    def __init__(self, max_transitions: int = 200, max_changes: int = 10_000) -> None:
        self.max_transitions = max_transitions
        self.max_changes = max_changes
        self.messages = 0
        self.nodes: dict[str, dict[str, Any]] = {}

    def feed(self, log_ns: int, msg: Any) -> None:
        """Take one DiagnosticArray (an rclpy message) logged at ``log_ns``."""
        self.messages += 1
        st = msg.header.stamp
        stamp_s = st.sec + st.nanosec * 1e-9
        log_s = log_ns * 1e-9
        for status in msg.status:
            raw = status.level
            level = raw[0] if isinstance(raw, (bytes, bytearray)) else int(raw)
            name = status.name or "(unnamed)"
            node = self.nodes.get(name)
            if node is None:
                node = self.nodes[name] = {
                    "messages": 0, "worst_level": level, "worst_level_name": "",
                    "level": None, "message": "", "transitions": [],
                    "transitions_dropped": 0, "values": {}, "first_log_time_s": log_s,
                    "last_log_time_s": log_s, "series": {}}
            node["messages"] += 1
            node["last_log_time_s"] = log_s
            node["worst_level"] = max(node["worst_level"], level)
            if level != node["level"]:
                if len(node["transitions"]) < self.max_transitions:
                    node["transitions"].append({
                        "log_time_s": log_s, "stamp_s": stamp_s, "level": level,
                        "level_name": level_name(level), "message": status.message})
                else:
                    node["transitions_dropped"] += 1
            node["level"] = level
            node["message"] = status.message
            values = {kv.key: kv.value for kv in status.values}
            node["values"] = values
            for key in TRACKED_KEYS:
                if key not in values:
                    continue
                series = node["series"].setdefault(key, [])
                if (not series or series[-1][1] != values[key]) and \
                        len(series) < self.max_changes:
                    series.append((log_s, values[key]))

    def result(self) -> dict[str, Any]:
        """JSON-able: ``messages`` and per node ``messages, worst_level(_name), level(_name),
        message, transitions, transitions_dropped, values, series`` (key -> [(t, value)])."""
        nodes = {}
        for name, n in self.nodes.items():
            nodes[name] = {**n, "worst_level_name": level_name(n["worst_level"]),
                           "level_name": level_name(n["level"]),
                           "series": {k: [list(p) for p in v] for k, v in n["series"].items()}}
        return {"messages": self.messages, "nodes": nodes}


def recorder_record(bag: Bag) -> dict[str, Any] | None:
    """The last ``epw_recorder`` MCAP metadata record of the bag's files (JSON values
    decoded), or None."""
    found: dict[str, Any] | None = None
    for name, meta in bag.metadata_records():
        if name == RECORDER_METADATA:
            found = {}
            for k, v in meta.items():
                try:
                    found[k] = json.loads(v)
                except ValueError:
                    found[k] = v
    return found


def diagnostics_log(bag: Bag, warnings: list[str]) -> DiagnosticsLog | None:
    """An empty log if ``bag`` has ``/diagnostics`` of the right type, else None (with a
    warning appended if the topic is there but cannot be read)."""
    info = bag.topics.get(c.DIAGNOSTICS)
    if info is None or info.message_count == 0:
        return None
    if info.type != DIAGNOSTICS_TYPE or info.serialization_format != "cdr":
        warnings.append(f"{c.DIAGNOSTICS}: has type {info.type} "
                        f"({info.serialization_format}), expected {DIAGNOSTICS_TYPE}: "
                        "not summarised")
        return None
    return DiagnosticsLog()


def read_diagnostics(data: bytes, lt: int, diag: DiagnosticsLog, errors: dict[str, int],
                     first_error: dict[str, str]) -> None:
    """Feed one serialized DiagnosticArray logged at ``lt`` (ns) to ``diag``; an undecodable
    one is counted in ``errors`` (the first error text kept in ``first_error``)."""
    try:
        msg = deserialize(data, DIAGNOSTICS_TYPE)
    except Exception as err:  # undecodable bytes: counted, the rest goes on
        errors[c.DIAGNOSTICS] = errors.get(c.DIAGNOSTICS, 0) + 1
        first_error.setdefault(c.DIAGNOSTICS, f"cannot deserialize {DIAGNOSTICS_TYPE}: {err}")
        return
    diag.feed(lt, msg)

