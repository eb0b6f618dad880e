"""Analysis of a recorded run: metrics, energy, real-time timing and plot-ready series.

:func:`analyze_bag` streams a bag (folder or lone ``.mcap``, read tolerantly through
:mod:`epw_msgs_py.storage.reader`) once, in bounded memory:

- the messages of one sample (one header stamp) are joined from the contract topics
  (wheel states, reference, currents, applied voltages, motor states, grade, steering state,
  odometry) and fed, in stamp order, to the offline simulation's own
  :class:`epw_sil.metrics.MetricsAccumulator` (exact over every sample; a metric whose
  topic is missing is reported as ``None``);
- energy integrals are exact sums over every sample interval (see :data:`ENERGY_METHOD`);
- plotted series are kept as min/max envelopes of at most ``buckets`` time buckets (the
  bucket width doubles as the run grows), the path as a stride-decimated polyline, and the
  slope and steering intervals as lists of (start, end) times.

Samples are joined by header stamp, never by log time (a recorder logs the receive time,
which in a lockstep SIL is around the ``/clock`` of the sample or the one before); the
headerless ``/epw/steering_angle`` (and a Float64 grade) holds its value in log-time order.
``/diagnostics`` (diagnostic_msgs/DiagnosticArray) is summarised per status name by
:class:`DiagnosticsLog`: worst level, level transitions, final key/values, and the drive
state / brake over log time; the recorder's ``epw_recorder`` metadata record (its anomaly
counters) is reported too.

Missing or mistyped topics, truncated files and undecodable messages are listed in
:attr:`RunAnalysis.warnings`; a bag with none of the project's topics gives a
:class:`RunAnalysis` whose ``has_project_topics`` is False.  Report writing (Markdown,
JSON, figures) is in :func:`write_report` and :func:`write_comparison`.

Times in the results are simulation time in s (header stamps); positions m (wheel angle x
R), velocities m/s, currents A, voltages V, torques N*m, energies J.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from heapq import heappop, heappush
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from epw_msgs_py import codec as cdr
from epw_msgs_py import contract as c
from epw_msgs_py.errors import BagError
from epw_msgs_py.storage.reader import Bag, open_bag
from epw_plant.params import EPWParams
from epw_sil.metrics import ROWS, MetricsAccumulator

__all__ = [
    "AnalysisError", "RunAnalysis", "Envelope", "analyze_bag", "write_report",
    "write_comparison", "metrics_markdown", "comparison_markdown", "default_out_dir",
    "PROJECT_TOPICS", "ENERGY_METHOD", "summary_lines", "comparison_json", "Progress",
    "DiagnosticsLog", "DIAGNOSTICS_TYPE",
]

ENERGY_METHOD = (
    "sum over sample intervals [t_k, t_k+1] of the applied (zero-order-hold) voltage of t_k "
    "times the trapezoidal mean of the measured currents at t_k and t_k+1; copper loss, "
    "mechanical output, friction and gravity power by the trapezoid rule on the samples"
)


class AnalysisError(ValueError):
    """A bag or output location that cannot be analysed or written at all."""


# --- topics -------------------------------------------------------------------------------
V3S = "geometry_msgs/msg/Vector3Stamped"
F64 = "std_msgs/msg/Float64"
JS = "sensor_msgs/msg/JointState"
JT = "trajectory_msgs/msg/JointTrajectory"
ODO = "nav_msgs/msg/Odometry"
STEERING_STATE = getattr(c, "STEERING_STATE", "/epw/steering_state")

# topic -> (accepted types, what the analysis takes from it)
PROJECT_TOPICS: dict[str, tuple[tuple[str, ...], str]] = {
    c.WHEEL_STATES: ((JS,), "wheel angles and rates (positions, velocities, errors)"),
    c.WHEEL_REFERENCE: ((JT,), "wheel reference (errors, Fig. 5)"),
    c.RIGHT_MOTOR_VOLTAGE: ((V3S,), "right applied Vd, Vq, |V| (energy, chattering)"),
    c.LEFT_MOTOR_VOLTAGE: ((V3S,), "left applied Vd, Vq, |V| (energy, chattering)"),
    c.RIGHT_MOTOR_CURRENT: ((V3S,), "right Id, Iq"),
    c.LEFT_MOTOR_CURRENT: ((V3S,), "left Id, Iq"),
    c.MOTOR_STATES: ((JS,), "Omega and Cem (mechanical output)"),
    c.GRADE: ((V3S, F64), "road grade (slope shading, gravity work)"),
    STEERING_STATE: ((V3S,), "shaped steering angle (steering shading)"),
    c.STEERING_ANGLE: ((F64,), "steering input (shading when there is no steering state)"),
    c.ODOM: ((ODO,), "path in the plane"),
}

# columns of one joined sample
(POS_R, POS_L, VEL_R, VEL_L, RP_R, RP_L, RV_R, RV_L, RA_R, RA_L,
 VD_R, VQ_R, VM_R, VD_L, VQ_L, VM_L, ID_R, IQ_R, ID_L, IQ_L,
 OM_R, OM_L, CEM_R, CEM_L, GRADE_C, DCMD, DELTA, DRATE, OX, OY, OYAW, STEER_IN) = range(32)
NCOL = 32

CORE_TOPICS = frozenset((
    c.WHEEL_STATES, c.WHEEL_REFERENCE, c.RIGHT_MOTOR_VOLTAGE, c.LEFT_MOTOR_VOLTAGE,
    c.RIGHT_MOTOR_CURRENT, c.LEFT_MOTOR_CURRENT, c.MOTOR_STATES,
))
"""Topics (those present) that must all carry a stamp for it to be a sample."""
OPTIONAL_COLUMNS = {c.GRADE: (GRADE_C, GRADE_C + 1), STEERING_STATE: (DCMD, DRATE + 1),
                    c.ODOM: (OX, OYAW + 1)}
"""Stamped topics that fill a sample when they carry its stamp (else their last values)."""

# metrics of MetricsAccumulator.summary() -> topics they need
_NEEDS: dict[str, tuple[str, ...]] = {
    "max_pos_error_m": (c.WHEEL_STATES, c.WHEEL_REFERENCE),
    "rms_pos_error_m": (c.WHEEL_STATES, c.WHEEL_REFERENCE),
    "max_vel_error_mps": (c.WHEEL_STATES, c.WHEEL_REFERENCE),
    "rms_vel_error_mps": (c.WHEEL_STATES, c.WHEEL_REFERENCE),
    "final_pos_m": (c.WHEEL_STATES,),
    "final_pos_error_m": (c.WHEEL_STATES, c.WHEEL_REFERENCE),
    "peak_v_mag_V": (c.RIGHT_MOTOR_VOLTAGE, c.LEFT_MOTOR_VOLTAGE),
    "peak_abs_i_d_A": (c.RIGHT_MOTOR_CURRENT, c.LEFT_MOTOR_CURRENT),
    "peak_abs_i_q_A": (c.RIGHT_MOTOR_CURRENT, c.LEFT_MOTOR_CURRENT),
    "peak_abs_cem_Nm": (c.MOTOR_STATES,),
    "tv_v_q_per_s_Vps": (c.RIGHT_MOTOR_VOLTAGE, c.LEFT_MOTOR_VOLTAGE),
    "rms_v_q_minus_ma_V": (c.RIGHT_MOTOR_VOLTAGE, c.LEFT_MOTOR_VOLTAGE),
}

# plotted series: name -> (unit, function of the block's columns)
SERIES = (
    "S_r", "S_l", "Sref_r", "Sref_l", "v_r", "v_l", "vref_r", "vref_l", "aref_r", "aref_l",
    "e_r", "e_l", "ev_r", "ev_l", "cem_r", "cem_l", "iq_r", "iq_l", "id_r", "id_l",
    "vd_r", "vd_l", "vq_r", "vq_l", "vm_r", "vm_l", "dSref", "grade", "delta",
)
SERIES_INDEX = {name: i for i, name in enumerate(SERIES)}

DIAGNOSTICS_TYPE = "diagnostic_msgs/msg/DiagnosticArray"
LEVEL_NAMES = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
TRACKED_KEYS = ("drive_state", "brake")
"""Diagnostic values kept over time (for the drive-state figure)."""
RECORDER_METADATA = "epw_recorder"
"""Name of the MCAP metadata record with a recorder's counters (see
epw_msgs_py.runtime.recorder)."""

REALTIME_KEYS = ("late", "missed", "miss", "overrun", "deadline", "dropped", "skipped")
"""Field names (substrings) counted as real-time timing counters in a stats topic."""


# --- bounded-memory reductions -------------------------------------------------------------
class Envelope:
    """Min/max of ``k`` series per time bucket, at most ``capacity`` buckets.

    Buckets are ``width`` s wide from ``t0``; when a time falls past the last bucket the
    buckets are merged pairwise and the width doubles.  ``points(i)`` gives a polyline that
    draws like the full-resolution series at the figure's pixel resolution.
    """

    def __init__(self, k: int, capacity: int = 2048) -> None:
        self.k = k
        self.capacity = max(16, int(capacity))
        self.t0: float | None = None
        self.width = 0.0
        self.lo = np.full((self.capacity, k), np.nan)
        self.hi = np.full((self.capacity, k), np.nan)
        self.used = 0

    def _coarsen(self) -> None:
        n = self.capacity // 2
        lo = self.lo.reshape(n, 2, self.k)
        hi = self.hi.reshape(n, 2, self.k)
        new_lo = np.full_like(self.lo, np.nan)
        new_hi = np.full_like(self.hi, np.nan)
        new_lo[:n] = np.fmin(lo[:, 0], lo[:, 1])
        new_hi[:n] = np.fmax(hi[:, 0], hi[:, 1])
        self.lo, self.hi = new_lo, new_hi
        self.width *= 2.0
        self.used = (self.used + 1) // 2

    def feed(self, t: np.ndarray, values: np.ndarray) -> None:
        """Add samples at sorted times ``t`` (s); ``values`` has shape (len(t), k)."""
        if len(t) == 0:
            return
        if self.t0 is None:
            self.t0 = float(t[0])
            span = float(t[-1]) - self.t0
            self.width = max(span / (self.capacity / 2), 1e-9)
        while float(t[-1]) - self.t0 >= self.width * self.capacity:
            self._coarsen()
        idx = ((t - self.t0) / self.width).astype(np.int64)
        np.clip(idx, 0, self.capacity - 1, out=idx)
        starts = np.flatnonzero(np.r_[True, idx[1:] != idx[:-1]])
        ids = idx[starts]
        with np.errstate(invalid="ignore"):
            blo = np.fmin.reduceat(values, starts, axis=0)
            bhi = np.fmax.reduceat(values, starts, axis=0)
        self.lo[ids] = np.fmin(self.lo[ids], blo)
        self.hi[ids] = np.fmax(self.hi[ids], bhi)
        self.used = max(self.used, int(ids[-1]) + 1)

    def points(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """``(t, y)`` polyline of series ``i``: each bucket's min then max at its centre."""
        if self.t0 is None:
            return np.empty(0), np.empty(0)
        lo = self.lo[: self.used, i]
        hi = self.hi[: self.used, i]
        ok = ~np.isnan(lo)
        tc = self.t0 + (np.arange(self.used)[ok] + 0.5) * self.width
        return np.repeat(tc, 2), np.column_stack((lo[ok], hi[ok])).ravel()

    def extent(self, i: int) -> tuple[float, float]:
        """(min, max) of series ``i`` over everything fed (NaN if nothing)."""
        lo = self.lo[: self.used, i]
        hi = self.hi[: self.used, i]
        if not np.any(~np.isnan(lo)):
            return math.nan, math.nan
        return float(np.nanmin(lo)), float(np.nanmax(hi))


class Decimated:
    """A polyline kept at a doubling stride so that at most ``capacity`` points remain."""

    def __init__(self, k: int, capacity: int = 4096) -> None:
        self.k = k
        self.capacity = capacity
        self.stride = 1
        self.count = 0
        self.kept: list[np.ndarray] = []
        self.n_kept = 0
        self.last: np.ndarray | None = None

    def feed(self, values: np.ndarray) -> None:
        """Append rows of shape (n, k)."""
        n = len(values)
        if n == 0:
            return
        first = (-self.count) % self.stride
        sel = values[first::self.stride]
        self.kept.append(sel)
        self.n_kept += len(sel)
        self.count += n
        self.last = values[-1]
        while self.n_kept > self.capacity:
            allv = np.concatenate(self.kept)[::2]
            self.kept = [allv]
            self.n_kept = len(allv)
            self.stride *= 2

    def array(self) -> np.ndarray:
        """The kept rows, with the very last row appended if it was not kept."""
        if not self.kept:
            return np.empty((0, self.k))
        arr = np.concatenate(self.kept)
        if self.last is not None and not np.array_equal(arr[-1], self.last):
            arr = np.vstack((arr, self.last))
        return arr


class Intervals:
    """Time intervals where a boolean condition holds, streamed; gaps up to ``gap`` s are
    bridged and at most ``limit`` intervals are kept (later ones are merged into the last)."""

    def __init__(self, gap: float = 0.0, limit: int = 200) -> None:
        self.gap = gap
        self.limit = limit
        self.closed: list[tuple[float, float]] = []
        self.start: float | None = None
        self.end: float | None = None

    def feed(self, t: np.ndarray, mask: np.ndarray) -> None:
        if not len(t):
            return
        on = np.flatnonzero(mask)
        if not len(on):
            return
        # runs of consecutive True indices
        breaks = np.flatnonzero(np.diff(on) > 1)
        run_starts = np.r_[on[0], on[breaks + 1]]
        run_ends = np.r_[on[breaks], on[-1]]
        for a, b in zip(t[run_starts], t[run_ends]):
            self._add(float(a), float(b))

    def _add(self, a: float, b: float) -> None:
        if self.end is not None and a - self.end <= self.gap:
            self.end = max(self.end, b)
            return
        if self.start is not None:
            if len(self.closed) >= self.limit:
                self.end = max(self.end or b, b)
                return
            self.closed.append((self.start, self.end if self.end is not None else self.start))
        self.start, self.end = a, b

    def result(self) -> list[tuple[float, float]]:
        out = list(self.closed)
        if self.start is not None:
            out.append((self.start, self.end if self.end is not None else self.start))
        return out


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


# --- the result ----------------------------------------------------------------------------
@dataclass
class RunAnalysis:
    """Everything :func:`analyze_bag` found in one bag (JSON via :meth:`to_json`)."""

    path: Path
    label: str
    wheel_radius_m: float
    bag_topics: dict[str, tuple[str, int]] = field(default_factory=dict)
    """Every topic of the bag: name -> (type, message count)."""
    used_topics: list[str] = field(default_factory=list)
    missing: dict[str, str] = field(default_factory=dict)
    """Project topic -> why it could not be used (absent, empty, wrong type)."""
    warnings: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    """What the tolerant reader could not read (truncated or corrupt files)."""
    messages_read: int = 0
    samples: int = 0
    incomplete_samples: int = 0
    out_of_order_samples: int = 0
    decode_errors: dict[str, int] = field(default_factory=dict)
    ts_s: float | None = None
    gaps: int = 0
    t_start_s: float | None = None
    t_end_s: float | None = None
    wheels: dict[str, dict[str, float | None]] | None = None
    energy: dict[str, float | None] | None = None
    realtime: dict[str, Any] | None = None
    envelope: Envelope | None = None
    path_xy: np.ndarray | None = None
    """Decimated odometry path, rows (t s, x m, y m)."""
    slope_intervals: list[tuple[float, float]] = field(default_factory=list)
    slope_change_intervals: list[tuple[float, float]] = field(default_factory=list)
    steering_intervals: list[tuple[float, float]] = field(default_factory=list)
    steering_change_intervals: list[tuple[float, float]] = field(default_factory=list)
    final_grade: float | None = None
    final_delta: float | None = None
    diagnostics: dict[str, Any] | None = None
    """:meth:`DiagnosticsLog.result` of ``/diagnostics``; None without that topic."""
    recorder: dict[str, Any] | None = None
    """The recorder's ``epw_recorder`` metadata record (anomaly counters), if any."""
    elapsed_s: float = 0.0

    @property
    def has_project_topics(self) -> bool:
        """True if at least one project topic could be read."""
        return bool(self.used_topics)

    @property
    def no_topics_reason(self) -> str:
        """Why nothing could be analysed ('' if something could)."""
        if self.has_project_topics:
            return ""
        declared = [t for t in PROJECT_TOPICS if t in self.bag_topics]
        if declared:
            return ("the project's topics are declared in this bag but none can be read "
                    f"(empty or of another type: {', '.join(declared)})")
        return "none of the project's topics are in this bag"

    @property
    def has(self) -> set[str]:
        return set(self.used_topics)

    def to_json(self) -> dict[str, Any]:
        """A JSON-able mapping (NaN written as null)."""
        return _clean({
            "bag": str(self.path),
            "label": self.label,
            "wheel_radius_m": self.wheel_radius_m,
            "has_project_topics": self.has_project_topics,
            "bag_topics": {k: {"type": t, "message_count": n}
                           for k, (t, n) in self.bag_topics.items()},
            "used_topics": self.used_topics,
            "missing_topics": self.missing,
            "problems": self.problems,
            "warnings": self.warnings,
            "messages_read": self.messages_read,
            "samples": self.samples,
            "incomplete_samples_dropped": self.incomplete_samples,
            "out_of_order_samples_dropped": self.out_of_order_samples,
            "decode_errors": self.decode_errors,
            "sample_period_s": self.ts_s,
            "sample_gaps": self.gaps,
            "t_start_s": self.t_start_s,
            "t_end_s": self.t_end_s,
            "wheels": self.wheels,
            "energy": self.energy,
            "energy_method": ENERGY_METHOD if self.energy else None,
            "realtime": self.realtime,
            "slope_intervals_s": self.slope_intervals,
            "slope_change_intervals_s": self.slope_change_intervals,
            "steering_intervals_s": self.steering_intervals,
            "steering_change_intervals_s": self.steering_change_intervals,
            "final_grade": self.final_grade,
            "final_steering_rad": self.final_delta,
            "diagnostics": self.diagnostics,
            "recorder": self.recorder,
            "analysis_time_s": self.elapsed_s,
        })


def _clean(o: Any) -> Any:
    if isinstance(o, float):
        return None if not math.isfinite(o) else o
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, np.generic):
        return _clean(o.item())
    return o


# --- progress -----------------------------------------------------------------------------
class Progress:
    """A one-line progress bar on ``stream`` (stderr), redrawn at most 5 times a second."""

    def __init__(self, total: int, label: str, stream: TextIO | None = None) -> None:
        self.total = max(int(total), 1)
        self.label = label
        self.stream = stream or sys.stderr
        self.t0 = time.monotonic()
        self.next = 0.0
        self.done = 0

    def update(self, done: int) -> None:
        self.done = done
        now = time.monotonic()
        if now < self.next:
            return
        self.next = now + 0.2
        self._draw(now)

    def _draw(self, now: float) -> None:
        frac = min(self.done / self.total, 1.0)
        bar = "#" * int(frac * 30)
        rate = self.done / max(now - self.t0, 1e-9)
        self.stream.write(
            f"\r{self.label[:30]:<30} [{bar:<30}] {frac * 100:5.1f}% "
            f"{self.done}/{self.total} msgs {rate / 1e3:7.1f}k/s"
        )
        self.stream.flush()

    def close(self) -> None:
        self._draw(time.monotonic())
        self.stream.write("\n")
        self.stream.flush()


# --- the streaming pass ---------------------------------------------------------------------
class _Order:
    """(right, left) indices of a JointState/JointTrajectory by joint names, cached."""

    def __init__(self, joints: tuple[str, str], topic: str) -> None:
        self.joints = joints
        self.topic = topic
        self.names: tuple[str, ...] | None = None
        self.idx = (0, 1)

    def __call__(self, names: tuple[str, ...]) -> tuple[int, int]:
        if names is self.names or names == self.names:
            return self.idx
        try:
            idx = (names.index(self.joints[0]), names.index(self.joints[1]))
        except ValueError:
            raise cdr.CdrError(
                f"joint names {list(names)}: expected {list(self.joints)}"
            ) from None
        self.names, self.idx = names, idx
        return idx


Handler = Callable[[bytes], tuple[int, int, Sequence[float]]]
"""Decodes one message to ``(stamp_ns, first column, values)``."""


def _handlers(types: dict[str, str]) -> dict[str, tuple[Handler | None, Callable[..., Any]]]:
    """Per usable project topic: (stamped handler or None, raw decoder)."""
    out: dict[str, tuple[Handler | None, Callable[..., Any]]] = {}

    def v3(col: int, n: int) -> Handler:
        def h(b: bytes) -> tuple[int, int, Sequence[float]]:
            t, x, y, z = cdr.read_vector3_stamped(b)
            return t, col, (x, y, z)[:n]
        return h

    for topic, typ in types.items():
        if topic == c.WHEEL_STATES:
            dec_ws = cdr.JointStateDecoder()
            order_ws = _Order(c.WHEEL_JOINTS, topic)

            def h_ws(b: bytes, dec=dec_ws, order=order_ws) -> tuple[int, int, Sequence[float]]:
                t, names, p, v, _e = dec(b)
                i, j = order(names)
                return t, POS_R, (p[i], p[j], v[i], v[j])
            out[topic] = (h_ws, dec_ws)
        elif topic == c.MOTOR_STATES:
            dec_ms = cdr.JointStateDecoder()
            order_ms = _Order(c.MOTOR_JOINTS, topic)

            def h_ms(b: bytes, dec=dec_ms, order=order_ms) -> tuple[int, int, Sequence[float]]:
                t, names, _p, v, e = dec(b)
                i, j = order(names)
                return t, OM_R, (v[i], v[j], e[i], e[j])
            out[topic] = (h_ms, dec_ms)
        elif topic == c.WHEEL_REFERENCE:
            dec_ref = cdr.JointTrajectoryDecoder()
            order_ref = _Order(c.WHEEL_JOINTS, topic)

            def h_ref(b: bytes, dec=dec_ref, order=order_ref) -> tuple[int, int, Sequence[float]]:
                t, names, pts = dec(b)
                i, j = order(names)
                p, v, a = pts[0][0], pts[0][1], pts[0][2]
                return t, RP_R, (p[i], p[j], v[i], v[j], a[i], a[j])
            out[topic] = (h_ref, dec_ref)
        elif topic == c.RIGHT_MOTOR_VOLTAGE:
            out[topic] = (v3(VD_R, 3), cdr.read_vector3_stamped)
        elif topic == c.LEFT_MOTOR_VOLTAGE:
            out[topic] = (v3(VD_L, 3), cdr.read_vector3_stamped)
        elif topic == c.RIGHT_MOTOR_CURRENT:
            out[topic] = (v3(ID_R, 2), cdr.read_vector3_stamped)
        elif topic == c.LEFT_MOTOR_CURRENT:
            out[topic] = (v3(ID_L, 2), cdr.read_vector3_stamped)
        elif topic == STEERING_STATE:
            out[topic] = (v3(DCMD, 3), cdr.read_vector3_stamped)
        elif topic == c.GRADE:
            if typ == V3S:
                out[topic] = (v3(GRADE_C, 1), cdr.read_vector3_stamped)
            else:
                out[topic] = (None, cdr.read_float64)
        elif topic == c.STEERING_ANGLE:
            out[topic] = (None, cdr.read_float64)
        elif topic == c.ODOM:
            def h_odom(b: bytes) -> tuple[int, int, Sequence[float]]:
                t, x, y, yaw, _v, _w = cdr.read_odometry(b)
                return t, OX, (x, y, yaw)
            out[topic] = (h_odom, cdr.read_odometry)
    return out


def _stats_topics(bag: Bag) -> list[str]:
    """Topics that look like a node's timing statistics (name contains 'stats' or
    'timing'), whatever their type."""
    return [
        n for n in bag.topics
        if n not in PROJECT_TOPICS and ("stats" in n.lower() or "timing" in n.lower())
    ]


def _numeric_fields(msg: Any, prefix: str = "") -> Iterable[tuple[str, float]]:
    """(dotted name, value) of every int/float field of a message, recursively.  Named
    values are also found where a message pairs names with numbers: a string list with
    numeric arrays of the same length (``name`` + ``position`` of a JointState gives
    ``position.<name>``), or a list of key/value items (diagnostic_msgs KeyValue)."""
    fields = getattr(msg, "get_fields_and_field_types", None)
    if fields is None:
        return
    values = {name: getattr(msg, name) for name in fields()}
    labels = next((v for v in values.values() if isinstance(v, list) and v
                   and all(isinstance(x, str) for x in v)), None)
    for name, v in values.items():
        full = f"{prefix}{name}"
        if isinstance(v, bool):
            continue
        if isinstance(v, (int, float)):
            yield full, float(v)
        elif hasattr(v, "get_fields_and_field_types"):
            yield from _numeric_fields(v, full + ".")
        elif isinstance(v, str):
            continue
        elif labels is not None and len(v) == len(labels) and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            for label, x in zip(labels, v):
                yield f"{full}.{label}", float(x)
        elif isinstance(v, (list, tuple)):
            for k, item in enumerate(v):
                if hasattr(item, "key") and hasattr(item, "value"):
                    try:
                        yield f"{full}.{item.key}", float(item.value)
                    except (TypeError, ValueError):
                        pass
                elif hasattr(item, "get_fields_and_field_types"):
                    sub = getattr(item, "name", "") or str(k)
                    yield from _numeric_fields(item, f"{full}[{sub}].")


class _Pass:
    """State of one streaming pass over a bag."""

    BLOCK = 4096
    MAX_PENDING = 4096
    """Samples waiting for their last message: a recorder logs receive times, and one topic
    can be received (so logged) hundreds of samples after another."""

    def __init__(self, run: RunAnalysis, params: EPWParams, buckets: int) -> None:
        self.run = run
        self.params = params
        self.R = run.wheel_radius_m
        self.acc: MetricsAccumulator | None = None
        self.first: tuple[Any, ...] | None = None
        self.last_stamp = -1
        self.stamps: list[int] = []
        self.rows: list[list[float]] = []
        self.prev_row: np.ndarray | None = None
        self.prev_t: float | None = None
        self.env = Envelope(len(SERIES), buckets)
        self.path = Decimated(3)
        self.slope = Intervals()
        self.slope_change = Intervals()
        self.steer = Intervals()
        self.steer_change = Intervals()
        self.first_row: np.ndarray | None = None
        self.energy = dict.fromkeys(
            ("input_J", "input_right_J", "input_left_J", "copper_J", "mechanical_J",
             "friction_J", "gravity_work_J"), 0.0)
        self.ts_ns: int | None = None

    # -- per sample
    def emit(self, stamp: int, row: list[float]) -> None:
        if stamp <= self.last_stamp:
            self.run.out_of_order_samples += 1
            return
        if self.ts_ns is None and self.last_stamp >= 0:
            self.ts_ns = stamp - self.last_stamp
            for iv in (self.slope, self.slope_change, self.steer, self.steer_change):
                iv.gap = 2.5e-9 * self.ts_ns  # bridge a sample or two
        self.last_stamp = stamp
        R = self.R
        args = (
            stamp * 1e-9,
            (row[POS_R] * R, row[POS_L] * R), (row[RP_R] * R, row[RP_L] * R),
            (row[VEL_R] * R, row[VEL_L] * R), (row[RV_R] * R, row[RV_L] * R),
            (row[VQ_R], row[VQ_L]), (row[VM_R], row[VM_L]),
            (row[ID_R], row[ID_L]), (row[IQ_R], row[IQ_L]), (row[CEM_R], row[CEM_L]),
        )
        acc = self.acc
        if acc is None:
            if self.first is None:
                self.first = args
            else:
                self._make_acc()
                self.acc.add(*args)  # type: ignore[union-attr]
        else:
            acc.add(*args)
        self.stamps.append(stamp)
        self.rows.append(row)
        if len(self.rows) >= self.BLOCK:
            self.flush_block()

    def _make_acc(self) -> None:
        ts_ns = self.ts_ns or 1_000_000
        self.acc = MetricsAccumulator(window=max(1, round(5_000_000 / ts_ns)))
        if self.first is not None:
            self.acc.add(*self.first)
            self.first = None

    # -- per block (numpy)
    def flush_block(self) -> None:
        if not self.rows:
            return
        a = np.array(self.rows, dtype=float)
        t = np.array(self.stamps, dtype=np.int64) * 1e-9
        self.rows, self.stamps = [], []
        if self.first_row is None:
            self.first_row = a[0].copy()
        p = self.params
        R = self.R
        S = a[:, [POS_R, POS_L]] * R
        Sr = a[:, [RP_R, RP_L]] * R
        v = a[:, [VEL_R, VEL_L]] * R
        vr = a[:, [RV_R, RV_L]] * R
        has = self.run.has
        delta = a[:, DELTA] if STEERING_STATE in has else a[:, STEER_IN]
        cols = np.column_stack((
            S, Sr, v, vr, a[:, [RA_R, RA_L]] * R,
            (S - Sr) * 1e3, (v - vr) * 1e3,
            a[:, [CEM_R, CEM_L]], a[:, [IQ_R, IQ_L]], a[:, [ID_R, ID_L]],
            a[:, [VD_R, VD_L]], a[:, [VQ_R, VQ_L]], a[:, [VM_R, VM_L]],
            (Sr[:, 1] - Sr[:, 0]) * 1e3, a[:, GRADE_C] * 100.0, np.degrees(delta),
        ))
        self.env.feed(t, cols)
        if c.ODOM in has:
            self.path.feed(np.column_stack((t, a[:, OX], a[:, OY])))
        g = a[:, GRADE_C]
        self.slope.feed(t, np.abs(g) > 1e-12)
        self.steer.feed(t, np.abs(delta) > 1e-12)
        # changes: compare with the previous sample (carried across blocks)
        prev = self.prev_row
        g_prev = np.r_[prev[GRADE_C] if prev is not None else g[0], g[:-1]]
        d_prev_val = (prev[DELTA] if STEERING_STATE in has else prev[STEER_IN]) \
            if prev is not None else delta[0]
        d_prev = np.r_[d_prev_val, delta[:-1]]
        self.slope_change.feed(t, np.abs(g - g_prev) > 1e-12)
        moving = np.abs(delta - d_prev) > 1e-12
        if STEERING_STATE in has:
            moving |= np.abs(a[:, DRATE]) > 1e-6
        self.steer_change.feed(t, moving)
        # energy over intervals, including the one joining the previous block
        if prev is not None:
            a2 = np.vstack((prev, a))
            t2 = np.r_[self.prev_t, t]
        else:
            a2, t2 = a, t
        if len(a2) >= 2:
            dt = np.diff(t2)
            if self.ts_ns:
                self.run.gaps += int(np.count_nonzero(dt > 1.5e-9 * self.ts_ns))
            k0, k1 = a2[:-1], a2[1:]
            e = self.energy
            for side, (vd, vq, i_d, i_q) in (("right", (VD_R, VQ_R, ID_R, IQ_R)),
                                             ("left", (VD_L, VQ_L, ID_L, IQ_L))):
                pin = k0[:, vd] * 0.5 * (k0[:, i_d] + k1[:, i_d]) \
                    + k0[:, vq] * 0.5 * (k0[:, i_q] + k1[:, i_q])
                ein = float(np.dot(dt, pin))
                e[f"input_{side}_J"] += ein
                e["input_J"] += ein

            def trap(x: np.ndarray) -> float:
                return float(np.dot(dt, 0.5 * (x[:-1] + x[1:])))

            cu = p.R_s * (a2[:, ID_R] ** 2 + a2[:, IQ_R] ** 2 + a2[:, ID_L] ** 2
                          + a2[:, IQ_L] ** 2)
            e["copper_J"] += trap(cu)
            e["mechanical_J"] += trap(a2[:, CEM_R] * a2[:, OM_R] + a2[:, CEM_L] * a2[:, OM_L])
            vv = a2[:, [VEL_R, VEL_L]] * R
            k_fr = p.c / (p.gear_ratio * p.R * p.R)
            e["friction_J"] += trap(k_fr * (vv[:, 0] ** 2 + vv[:, 1] ** 2))
            gg = a2[:, GRADE_C]
            sin_psi = gg / np.sqrt(1.0 + gg * gg)
            e["gravity_work_J"] += trap(p.grade_force_mass * p.g * sin_psi
                                        * (vv[:, 0] + vv[:, 1]))
        self.prev_row = a[-1].copy()
        self.prev_t = float(t[-1])


def default_out_dir(bag_path: str | os.PathLike[str]) -> Path:
    """``BAG/report`` for a bag folder, ``<stem>_report`` beside a lone ``.mcap`` file."""
    p = Path(bag_path)
    return p / "report" if p.is_dir() else p.with_name(p.stem + "_report")


def _usable(bag: Bag, run: RunAnalysis) -> dict[str, str]:
    types: dict[str, str] = {}
    for topic, (accepted, what) in PROJECT_TOPICS.items():
        info = bag.topics.get(topic)
        if info is None:
            run.missing[topic] = f"not in the bag (needed for {what})"
        elif info.type not in accepted:
            run.missing[topic] = (
                f"has type {info.type}, expected {' or '.join(accepted)} (needed for {what})"
            )
        elif info.message_count == 0:
            run.missing[topic] = f"has no messages (needed for {what})"
        elif info.serialization_format != "cdr":
            run.missing[topic] = f"serialization {info.serialization_format!r} is not cdr"
        else:
            types[topic] = info.type
    # steering_angle is only a fallback for the shading
    if STEERING_STATE in types:
        run.missing.pop(c.STEERING_ANGLE, None)
    elif c.STEERING_ANGLE in types:
        run.missing.pop(STEERING_STATE, None)
    return types


def analyze_bag(
    path: str | os.PathLike[str],
    *,
    params: EPWParams | None = None,
    wheel_radius: float | None = None,
    label: str | None = None,
    buckets: int = 2048,
    progress: bool | TextIO = False,
) -> RunAnalysis:
    """Analyse the bag at ``path`` in one streaming pass (see the module doc).

    ``params``: Table 1 values for the energy split (default :class:`EPWParams`);
    ``wheel_radius`` (m) overrides ``params.R`` for wheel positions; ``progress``: True or
    a stream for a progress bar.  Raises :class:`AnalysisError` if ``path`` is not a
    readable bag at all; everything else is reported in the result.
    """
    t_start = time.perf_counter()
    p = params or EPWParams()
    R = float(wheel_radius) if wheel_radius is not None else p.R
    if not (math.isfinite(R) and R > 0):
        raise AnalysisError(f"wheel radius {R!r} m: must be a finite number > 0")
    bag_path = Path(path)
    try:
        bag = open_bag(bag_path, tolerant=True)
    except BagError as err:
        raise AnalysisError(f"cannot analyse {bag_path}: {err}") from err
    run = RunAnalysis(path=bag_path, label=label or _default_label(bag_path), wheel_radius_m=R)
    with bag:
        run.problems = list(bag.problems)
        run.warnings.extend(bag.notes)
        run.bag_topics = {n: (t.type, t.message_count) for n, t in bag.topics.items()}
        types = _usable(bag, run)
        run.used_topics = sorted(types)
        stats = _stats_topics(bag)
        run.recorder = _recorder_record(bag)
        diag = _diagnostics_usable(bag, run)
        if not types:
            if diag is not None:
                _diagnostics_only(bag, run, diag)
            run.elapsed_s = time.perf_counter() - t_start
            return run
        _stream(bag, run, types, stats, p, buckets, progress, diag)
    run.elapsed_s = time.perf_counter() - t_start
    return run


def _recorder_record(bag: Bag) -> dict[str, Any] | None:
    """The last ``epw_recorder`` MCAP metadata record of the bag's files (JSON values
    decoded), or None."""
    found: dict[str, Any] | None = None
    for mf in getattr(bag, "_mcaps", ()):
        for name, meta in mf.info.metadata:
            if name == RECORDER_METADATA:
                found = {}
                for k, v in meta.items():
                    try:
                        found[k] = json.loads(v)
                    except ValueError:
                        found[k] = v
    return found


def _diagnostics_usable(bag: Bag, run: RunAnalysis) -> DiagnosticsLog | None:
    info = bag.topics.get(c.DIAGNOSTICS)
    if info is None or info.message_count == 0:
        return None
    if info.type != DIAGNOSTICS_TYPE or info.serialization_format != "cdr":
        run.warnings.append(f"{c.DIAGNOSTICS}: has type {info.type} "
                            f"({info.serialization_format}), expected {DIAGNOSTICS_TYPE}: "
                            "not summarised")
        return None
    return DiagnosticsLog()


def _read_diagnostics(data: bytes, lt: int, diag: DiagnosticsLog, errors: dict[str, int],
                      first_error: dict[str, str]) -> None:
    from epw_msgs_py.convert import deserialize

    try:
        msg = deserialize(data, DIAGNOSTICS_TYPE)
    except Exception as err:  # undecodable bytes: counted, the rest goes on
        errors[c.DIAGNOSTICS] = errors.get(c.DIAGNOSTICS, 0) + 1
        first_error.setdefault(c.DIAGNOSTICS, f"cannot deserialize {DIAGNOSTICS_TYPE}: {err}")
        return
    diag.feed(lt, msg)


def _diagnostics_only(bag: Bag, run: RunAnalysis, diag: DiagnosticsLog) -> None:
    """A bag without drive topics: only its /diagnostics."""
    first_error: dict[str, str] = {}
    for _topic, lt, data in bag.messages([c.DIAGNOSTICS]):
        run.messages_read += 1
        _read_diagnostics(data, lt, diag, run.decode_errors, first_error)
    for topic, n in run.decode_errors.items():
        run.warnings.append(f"{topic}: {n} message(s) could not be decoded "
                            f"(first: {first_error.get(topic, '?')})")
    run.diagnostics = diag.result()


def _default_label(p: Path) -> str:
    name = p.name if p.is_dir() else p.stem
    return name or str(p)


def _stream(
    bag: Bag, run: RunAnalysis, types: dict[str, str], stats: list[str], p: EPWParams,
    buckets: int, progress: bool | TextIO, diag: DiagnosticsLog | None = None,
) -> None:
    st = _Pass(run, p, buckets)
    handlers = _handlers(types)
    # Samples are joined by header stamp, in stamp order whatever order the topics were
    # logged in (a recorder logs receive times).  Core topics must all deliver a stamp for a
    # sample to count; optional stamped ones (grade, steering state, odometry) fill it when
    # they do, else the values of the latest earlier sample that had them.  A sample with
    # its core complete waits for its optional topics until a later sample's core is
    # complete too (a sparse optional topic then does not hold it up for long).
    joined = [t for t, (h, _d) in handlers.items() if h is not None]
    bits = {t: 1 << i for i, t in enumerate(joined)}
    core = sum(bits[t] for t in joined if t in CORE_TOPICS)
    full = sum(bits.values())
    optional = [(bits[t], OPTIONAL_COLUMNS[t]) for t in joined if t not in CORE_TOPICS]
    held_col = {c.GRADE: GRADE_C, c.STEERING_ANGLE: STEER_IN}
    table: dict[str, tuple[int, Any, int]] = {}
    for topic, (h, dec) in handlers.items():
        if h is not None:
            table[topic] = (bits[topic], h, -1)
        else:
            table[topic] = (0, dec, held_col[topic])
    held = [0.0] * NCOL
    held_cols = [col for _t, (_b, _h, col) in table.items() if col >= 0]
    template = [0.0] * NCOL + [0]
    pending: dict[int, list[Any]] = {}  # stamp -> the sample's row (+ topic mask)
    order: list[int] = []  # heap of the pending stamps
    newest = [-1]  # the newest stamp whose core is complete
    stats_seen: dict[str, dict[str, float]] = {}
    stats_msgs: dict[str, int] = {}
    errors = run.decode_errors
    first_error: dict[str, str] = {}
    wanted = list(table) + stats + ([c.DIAGNOSTICS] if diag is not None else [])
    total = sum(bag.topics[t].message_count for t in wanted)
    bar = None
    if progress:
        bar = Progress(total, run.label, None if progress is True else progress)
    n = 0
    emit = st.emit

    def finish(stamp: int, slot: list[Any]) -> None:
        mask = slot[NCOL]
        for bit, (c0, c1) in optional:
            if mask & bit:
                held[c0:c1] = slot[c0:c1]
            else:
                slot[c0:c1] = held[c0:c1]
        for col in held_cols:
            slot[col] = held[col]
        del slot[NCOL:]
        emit(stamp, slot)

    def drain() -> None:
        """Emit the pending samples that are ready, lowest stamp first."""
        while order:
            first = order[0]
            s = pending[first]
            mask = s[NCOL]
            if first <= st.last_stamp:  # a message of a sample already emitted
                heappop(order)
                del pending[first]
                if mask & core:
                    run.out_of_order_samples += 1
                continue
            if mask & core != core or (mask != full and first >= newest[0]):
                return
            heappop(order)
            del pending[first]
            finish(first, s)

    for topic, _lt, data in bag.messages(wanted):
        n += 1
        if bar is not None and not n & 4095:
            bar.update(n)
        ent = table.get(topic)
        if ent is None:
            if topic == c.DIAGNOSTICS and diag is not None:
                _read_diagnostics(data, _lt, diag, errors, first_error)
            else:
                _read_stats(topic, data, bag, stats_seen, stats_msgs, errors, first_error)
            continue
        bit, h, col = ent
        try:
            if bit == 0:
                held[col] = h(data)
                continue
            stamp, c0, vals = h(data)
        except (cdr.CdrError, IndexError, ValueError) as err:
            errors[topic] = errors.get(topic, 0) + 1
            first_error.setdefault(topic, str(err))
            continue
        slot = pending.get(stamp)
        if slot is None:
            if stamp <= st.last_stamp and not bit & core:
                continue  # an optional topic's message after its sample went out
            slot = pending[stamp] = template.copy()
            heappush(order, stamp)
            if len(pending) > _Pass.MAX_PENDING:
                old = heappop(order)
                s_old = pending.pop(old)
                if core and s_old[NCOL] & core == core:
                    finish(old, s_old)
                elif s_old[NCOL] & core:
                    run.incomplete_samples += 1
        slot[c0:c0 + len(vals)] = vals
        mask = slot[NCOL] = slot[NCOL] | bit
        if core and mask & core == core:
            if bit & core and stamp > newest[0]:
                newest[0] = stamp
            drain()
    for stamp in sorted(pending):
        s = pending[stamp]
        if core and s[NCOL] & core == core:
            finish(stamp, s)
        elif s[NCOL] & core:
            run.incomplete_samples += 1
    if bar is not None:
        bar.update(n)
        bar.close()
    run.messages_read = n
    if st.acc is None and st.first is not None:
        st._make_acc()
    st.flush_block()
    _conclude(run, st, p, types, first_error, stats, stats_seen, stats_msgs)
    if diag is not None:
        run.diagnostics = diag.result()


def _read_stats(
    topic: str, data: bytes, bag: Bag, seen: dict[str, dict[str, float]],
    counts: dict[str, int], errors: dict[str, int], first_error: dict[str, str],
) -> None:
    from epw_msgs_py.convert import deserialize

    try:
        msg = deserialize(data, bag.topics[topic].type)
    except Exception as err:  # any type the installed packages cannot decode
        errors[topic] = errors.get(topic, 0) + 1
        first_error.setdefault(topic, f"cannot deserialize {bag.topics[topic].type}: {err}")
        return
    counts[topic] = counts.get(topic, 0) + 1
    cur = seen.setdefault(topic, {})
    for name, value in _numeric_fields(msg):
        low = name.lower()
        if any(k in low for k in REALTIME_KEYS):
            cur[name] = max(cur.get(name, value), value) if "max" in low else value


def _conclude(
    run: RunAnalysis, st: _Pass, p: EPWParams, types: dict[str, str],
    first_error: dict[str, str], stats: list[str], stats_seen: dict[str, dict[str, float]],
    stats_msgs: dict[str, int],
) -> None:
    has = set(types)
    run.ts_s = st.ts_ns * 1e-9 if st.ts_ns else None
    for topic, n in run.decode_errors.items():
        run.warnings.append(f"{topic}: {n} message(s) could not be decoded "
                            f"(first: {first_error.get(topic, '?')})")
    if run.incomplete_samples:
        run.warnings.append(
            f"{run.incomplete_samples} sample(s) lacked a message on some topic and were left "
            "out (a cut-off end, or a topic that stopped)")
    if run.out_of_order_samples:
        run.warnings.append(f"{run.out_of_order_samples} sample(s) with repeated or "
                            "decreasing stamps were left out")
    if run.gaps:
        run.warnings.append(f"{run.gaps} gap(s) longer than 1.5 sample periods between samples")
    acc = st.acc
    run.samples = acc.n if acc is not None else 0
    if acc is not None and acc.n:
        run.t_start_s, run.t_end_s = acc.t_first, acc.t_last
        summary = acc.summary()
        for key, needs in _NEEDS.items():
            lack = [t for t in needs if t not in has]
            if lack:
                for side in summary:
                    summary[side][key] = None  # type: ignore[assignment]
        run.wheels = summary  # type: ignore[assignment]
    elif not has & CORE_TOPICS:
        run.warnings.append("no samples: none of the drive topics ("
                            + ", ".join(sorted(CORE_TOPICS)) + ") can be read")
    else:
        run.warnings.append("no complete sample: the drive topics never shared a stamp")
    run.envelope = st.env if run.samples else None
    if c.ODOM in has and run.samples:
        run.path_xy = st.path.array()
    run.slope_intervals = st.slope.result()
    run.slope_change_intervals = st.slope_change.result()
    run.steering_intervals = st.steer.result()
    run.steering_change_intervals = st.steer_change.result()
    if st.prev_row is not None:
        last = st.prev_row
        run.final_grade = float(last[GRADE_C]) if c.GRADE in has else None
        if STEERING_STATE in has:
            run.final_delta = float(last[DELTA])
        elif c.STEERING_ANGLE in has:
            run.final_delta = float(last[STEER_IN])
    run.energy = _energy(st, p, has) if run.samples > 1 else None
    run.realtime = _realtime(stats, stats_seen, stats_msgs, run)


def _energy(st: _Pass, p: EPWParams, has: set[str]) -> dict[str, float | None] | None:
    need = {c.RIGHT_MOTOR_VOLTAGE, c.LEFT_MOTOR_VOLTAGE, c.RIGHT_MOTOR_CURRENT,
            c.LEFT_MOTOR_CURRENT}
    if not need <= has:
        return None
    e: dict[str, float | None] = dict(st.energy)
    first, last = st.first_row, st.prev_row
    assert first is not None and last is not None

    def w_mag(r: np.ndarray) -> float:
        return 0.5 * (p.L_d * (r[ID_R] ** 2 + r[ID_L] ** 2) + p.L_q * (r[IQ_R] ** 2
                                                                        + r[IQ_L] ** 2))

    e["magnetic_change_J"] = w_mag(last) - w_mag(first)
    if c.MOTOR_STATES in has:
        e["electrical_residual_J"] = (e["input_J"] - e["copper_J"] - e["mechanical_J"]
                                      - e["magnetic_change_J"])  # type: ignore[operator]
        if c.WHEEL_STATES in has:
            e["kinetic_change_J"] = (e["mechanical_J"] - e["friction_J"]  # type: ignore
                                     - (e["gravity_work_J"] if c.GRADE in has else 0.0))
    else:
        e["mechanical_J"] = None
    if c.WHEEL_STATES not in has:
        e["friction_J"] = None
        e["gravity_work_J"] = None
    elif c.GRADE not in has:
        e["gravity_work_J"] = None
    return e


def _realtime(
    stats: list[str], seen: dict[str, dict[str, float]], msgs: dict[str, int],
    run: RunAnalysis,
) -> dict[str, Any] | None:
    if not stats:
        return None
    out: dict[str, Any] = {"topics": {}}
    for topic in stats:
        out["topics"][topic] = {
            "type": run.bag_topics[topic][0],
            "messages": msgs.get(topic, 0),
            "counters": seen.get(topic, {}),
        }
        if msgs.get(topic) and not seen.get(topic):
            run.warnings.append(f"{topic}: no field named like a late/missed counter "
                                f"({', '.join(REALTIME_KEYS)})")
    return out


# --- reports ---------------------------------------------------------------------------------
_ENERGY_ROWS = (
    ("electrical input Σ(Vd·Id + Vq·Iq)", "input_J"),
    ("  of which right motor", "input_right_J"),
    ("  of which left motor", "input_left_J"),
    ("copper loss R_s(Id² + Iq²)", "copper_J"),
    ("magnetic energy change", "magnetic_change_J"),
    ("mechanical output Cem·Ω", "mechanical_J"),
    ("electrical residual (input − copper − magnetic − mechanical)", "electrical_residual_J"),
    ("friction loss (Table 1 f_v, f_w)", "friction_J"),
    ("work against gravity", "gravity_work_J"),
    ("kinetic energy change (mechanical − friction − gravity)", "kinetic_change_J"),
)


def _fmt(v: float | None, scale: float = 1.0) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    return f"{v * scale:.6g}"


def _topic_list(run: RunAnalysis) -> str:
    if not run.bag_topics:
        return "(no topics)"
    return ", ".join(f"`{n}` ({t}, {k} msgs)" for n, (t, k) in sorted(run.bag_topics.items()))


def summary_lines(run: RunAnalysis) -> list[str]:
    """Short plain-text lines for a terminal: what was read and what is missing."""
    lines = [f"{run.path}: {len(run.bag_topics)} topic(s), {run.messages_read} message(s) "
             f"analysed in {run.elapsed_s:.2f} s"]
    if not run.has_project_topics:
        lines.append(f"  {run.no_topics_reason}; it has: "
                     + _topic_list(run).replace("`", ""))
        return lines + _diagnostics_lines(run)
    lines.append(f"  {run.samples} sample(s)"
                 + (f", Ts = {run.ts_s * 1e3:.6g} ms" if run.ts_s else "")
                 + (f", t = {run.t_start_s:.6g} .. {run.t_end_s:.6g} s"
                    if run.t_start_s is not None else ""))
    for topic, why in run.missing.items():
        lines.append(f"  missing {topic}: {why}")
    for prob in run.problems:
        lines.append(f"  problem: {prob}")
    for w in run.warnings:
        lines.append(f"  warning: {w}")
    return lines + _diagnostics_lines(run)


def _diagnostics_lines(run: RunAnalysis) -> list[str]:
    lines = []
    for name, n in ((run.diagnostics or {}).get("nodes") or {}).items():
        lines.append(f"  diagnostics {name}: worst {n['worst_level_name']}, final "
                     f"{n['level_name']} ({n['message']})")
    r = run.recorder
    if r is not None and (str(r.get("anomalies", "0")) != "0"
                          or str(r.get("callback_errors", "0")) != "0"):
        lines.append(f"  recorder: {r.get('anomalies')} stamp anomalies, "
                     f"{r.get('callback_errors')} callback errors")
    return lines


def metrics_markdown(run: RunAnalysis, figures: Sequence[Path] = ()) -> str:
    """The report of one run as Markdown."""
    out = [f"# Analysis of `{run.path}`", ""]
    out.append(f"- label: {run.label}")
    out.append(f"- topics in the bag: {len(run.bag_topics)}; messages analysed: "
               f"{run.messages_read}; analysis time {run.elapsed_s:.2f} s")
    if not run.has_project_topics:
        out += ["", f"**{run.no_topics_reason[0].upper()}{run.no_topics_reason[1:]}** "
                "(expected e.g. "
                f"`{c.WHEEL_STATES}`, `{c.WHEEL_REFERENCE}`, `{c.RIGHT_MOTOR_VOLTAGE}`). "
                "It has: " + _topic_list(run) + ".", ""]
        out += _problem_lines(run)
        return "\n".join(out) + "\n"
    out.append(f"- samples: {run.samples}"
               + (f", sample period {run.ts_s * 1e3:.6g} ms" if run.ts_s else "")
               + (f", simulation time {run.t_start_s:.6g} to {run.t_end_s:.6g} s"
                  if run.t_start_s is not None else ""))
    out.append(f"- wheel radius R = {run.wheel_radius_m:g} m (positions = wheel angle × R)")
    if run.final_grade is not None:
        out.append(f"- final grade {run.final_grade * 100:.4g} %; slope changing "
                   f"{_ivals(run.slope_change_intervals)}")
    if run.final_delta is not None:
        out.append(f"- final steering angle {math.degrees(run.final_delta):.4g}°; steering "
                   f"moving {_ivals(run.steering_change_intervals)}")
    out.append("")
    out += _problem_lines(run)
    out += ["## Tracking and drive (per wheel)", "",
            "Errors are e = S − S_ref (measured minus reference).", "",
            "| metric | right | left | unit |", "|---|---:|---:|---|"]
    wheels = run.wheels or {}
    for label, key, scale, unit in ROWS:
        r = wheels.get("right", {}).get(key)
        lft = wheels.get("left", {}).get(key)
        out.append(f"| {label.replace('|', '&#124;')} | {_fmt(r, scale)} | "
                   f"{_fmt(lft, scale)} | {unit} |")
    out.append("")
    out += ["## Energy", ""]
    if run.energy is None:
        out += ["n/a: needs both motors' applied voltages and currents.", ""]
    else:
        out += [f"Method: {ENERGY_METHOD}.", "", "| quantity | J |", "|---|---:|"]
        for label, key in _ENERGY_ROWS:
            if key in run.energy:
                out.append(f"| {label} | {_fmt(run.energy[key])} |")
        out.append("")
    out += ["## Real-time command timing", ""]
    if run.realtime is None:
        out += ["No timing statistics topic in this bag (an offline or lockstep run): no "
                "late or missed commands to report.", ""]
    else:
        out += ["| topic | counter | value |", "|---|---|---:|"]
        for topic, info in run.realtime["topics"].items():
            if not info["counters"]:
                out.append(f"| `{topic}` | (no late/missed counter; {info['messages']} msgs) "
                           "| n/a |")
            for name, value in info["counters"].items():
                out.append(f"| `{topic}` | {name} | {value:g} |")
        out.append("")
    out += diagnostics_markdown(run)
    if figures:
        out += ["## Figures", ""]
        out += [f"- [{f.name}]({f.name})" for f in figures]
        out.append("")
    return "\n".join(out) + "\n"


def _cell(text: Any) -> str:
    return str(text).replace("|", "&#124;").replace("\n", " ")


def diagnostics_markdown(run: RunAnalysis) -> list[str]:
    """Lines of the ``/diagnostics`` and recorder sections (none if the bag has neither)."""
    out: list[str] = []
    d = run.diagnostics
    if d is not None:
        out += [f"## Node diagnostics ({c.DIAGNOSTICS})", "",
                f"{d['messages']} message(s). Times: log time (the recorder's receive time) "
                "and the status's header stamp, s.", "",
                "| node | messages | worst level | final level | final message |",
                "|---|---:|---|---|---|"]
        for name, n in d["nodes"].items():
            out.append(f"| `{name}` | {n['messages']} | {n['worst_level_name']} | "
                       f"{n['level_name']} | {_cell(n['message'])} |")
        out.append("")
        for name, n in d["nodes"].items():
            out += [f"### `{name}`", "", "Level transitions:", "",
                    "| log time (s) | stamp (s) | level | message |", "|---:|---:|---|---|"]
            for tr in n["transitions"]:
                out.append(f"| {tr['log_time_s']:.6g} | {tr['stamp_s']:.6f} | "
                           f"{tr['level_name']} | {_cell(tr['message'])} |")
            if n["transitions_dropped"]:
                out.append(f"| | | | (+{n['transitions_dropped']} more transitions) |")
            out.append("")
            if n["values"]:
                out += ["Final values:", "", "| key | value |", "|---|---|"]
                out += [f"| {_cell(k)} | {_cell(v)} |" for k, v in n["values"].items()]
                out.append("")
    r = run.recorder
    if r is not None:
        out += ["## Recorder", ""]
        out.append(f"- receive time: {r.get('receive_time', '?')}; messages "
                   f"{r.get('messages', '?')}; stamp anomalies {r.get('anomalies', '?')}; "
                   f"callback errors {r.get('callback_errors', '?')}")
        by_topic = r.get("anomalies_by_topic")
        if isinstance(by_topic, dict):
            for topic, kinds in by_topic.items():
                what = ", ".join(f"{k} {v}" for k, v in kinds.items()) \
                    if isinstance(kinds, dict) else str(kinds)
                out.append(f"- `{topic}`: {what}")
        out.append("")
    return out


def _ivals(iv: list[tuple[float, float]]) -> str:
    if not iv:
        return "never"
    shown = ", ".join(f"{a:.4g}–{b:.4g} s" for a, b in iv[:6])
    return shown + (f" (+{len(iv) - 6} more)" if len(iv) > 6 else "")


def _problem_lines(run: RunAnalysis) -> list[str]:
    lines: list[str] = []
    if run.missing or run.problems or run.warnings:
        lines += ["## Warnings", ""]
        lines += [f"- missing `{t}`: {why}" for t, why in run.missing.items()]
        lines += [f"- problem reading the bag: {p}" for p in run.problems]
        lines += [f"- {w}" for w in run.warnings]
        lines.append("")
    return lines


def _prepare_dir(out_dir: Path) -> Path:
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise AnalysisError(f"cannot create report folder {out_dir}: {err.strerror}") from err
    if not os.access(out_dir, os.W_OK):
        raise AnalysisError(f"report folder {out_dir} is not writable; choose one with --out")
    return out_dir


def write_report(run: RunAnalysis, out_dir: str | os.PathLike[str], *,
                 figures: bool = True) -> list[Path]:
    """Write ``metrics.md``, ``metrics.json`` and (if there is data) the figures into
    ``out_dir``; returns the files written."""
    out = _prepare_dir(Path(out_dir))
    written: list[Path] = []
    figs: list[Path] = []
    if figures and (run.samples or run.diagnostics):
        from epw_sil import analysis_plots

        figs = analysis_plots.run_figures([run], out) if run.samples else []
        drive = analysis_plots.diagnostics_figure(run, out)
        if drive is not None:
            figs.append(drive)
        written += figs
    md = out / "metrics.md"
    js = out / "metrics.json"
    try:
        md.write_text(metrics_markdown(run, figs), encoding="utf-8")
        js.write_text(json.dumps(run.to_json(), indent=2) + "\n", encoding="utf-8")
    except OSError as err:
        raise AnalysisError(f"cannot write the report into {out}: {err.strerror}") from err
    return [md, js, *written]


# --- comparison ------------------------------------------------------------------------------
def comparison_markdown(runs: Sequence[RunAnalysis]) -> str:
    """One table of every run's metrics side by side (ratios to the first run)."""
    base = runs[0]
    head = "| metric | unit | " + " | ".join(r.label for r in runs)
    sep = "|---|---|" + "---:|" * len(runs)
    if len(runs) > 1:
        head += " | " + " | ".join(f"{r.label} / {base.label}" for r in runs[1:])
        sep += "---:|" * (len(runs) - 1)
    lines = ["# Comparison", ""]
    lines += [f"- {r.label}: `{r.path}` ({r.samples} samples"
              + ("" if r.has_project_topics else ", none of the project's topics")
              + (f", {len(r.warnings) + len(r.missing) + len(r.problems)} warning(s)"
                 if r.warnings or r.missing or r.problems else "") + ")" for r in runs]
    lines += ["", head + " |", sep]
    for key_label, unit, values in _comparison_rows(runs):
        cells = [_fmt(v) for v in values]
        ratios = []
        for v in values[1:]:
            b = values[0]
            ratios.append("n/a" if v is None or b is None or b == 0 else f"{v / b:.3g}")
        lines.append(f"| {key_label} | {unit} | " + " | ".join(cells + ratios) + " |")
    lines.append("")
    lines.append(f"Energy: {ENERGY_METHOD}.")
    return "\n".join(lines) + "\n"


def _comparison_rows(
    runs: Sequence[RunAnalysis],
) -> list[tuple[str, str, list[float | None]]]:
    rows: list[tuple[str, str, list[float | None]]] = []
    for label, key, scale, unit in ROWS:
        for side in ("right", "left"):
            vals: list[float | None] = []
            for r in runs:
                v = (r.wheels or {}).get(side, {}).get(key)
                vals.append(None if v is None else v * scale)
            rows.append((f"{label.replace('|', '&#124;')} ({side})", unit, vals))
    for label, key in _ENERGY_ROWS:
        vals = [None if r.energy is None else r.energy.get(key) for r in runs]
        if any(v is not None for v in vals):
            rows.append((label, "J", vals))
    late: dict[str, list[float | None]] = {}
    for i, r in enumerate(runs):
        for topic, info in ((r.realtime or {}).get("topics") or {}).items():
            for name, value in info["counters"].items():
                late.setdefault(f"{topic} {name}", [None] * len(runs))[i] = value
    rows += [(name, "count", vals) for name, vals in late.items()]
    worst: dict[str, list[float | None]] = {}
    for i, r in enumerate(runs):
        for name, n in ((r.diagnostics or {}).get("nodes") or {}).items():
            worst.setdefault(f"{name} worst diagnostic level", [None] * len(runs))[i] = \
                float(n["worst_level"])
    rows += [(name, "0 OK, 1 WARN, 2 ERROR", vals) for name, vals in worst.items()]
    return rows


def comparison_json(runs: Sequence[RunAnalysis]) -> dict[str, Any]:
    """The comparison as a JSON-able mapping: each run's full metrics, in order."""
    return _clean({
        "runs": [r.to_json() for r in runs],
        "table": [{"metric": m, "unit": u, "values": dict(zip([r.label for r in runs], v))}
                  for m, u, v in _comparison_rows(runs)],
    })


def write_comparison(runs: Sequence[RunAnalysis], out_dir: str | os.PathLike[str], *,
                     figures: bool = True) -> list[Path]:
    """Write ``comparison.md``/``comparison.json`` and overlay figures of ``runs``."""
    if not runs:
        raise AnalysisError("nothing to compare: no runs")
    labels = [r.label for r in runs]
    if len(set(labels)) != len(labels):
        for i, r in enumerate(runs):
            r.label = f"{i + 1}:{r.label}"
    out = _prepare_dir(Path(out_dir))
    written: list[Path] = []
    with_data = [r for r in runs if r.samples]
    if figures and with_data:
        from epw_sil import analysis_plots

        written += analysis_plots.run_figures(with_data, out)
    md, js = out / "comparison.md", out / "comparison.json"
    try:
        md.write_text(comparison_markdown(runs), encoding="utf-8")
        js.write_text(json.dumps(comparison_json(runs), indent=2) + "\n", encoding="utf-8")
    except OSError as err:
        raise AnalysisError(f"cannot write the comparison into {out}: {err.strerror}") from err
    return [md, js, *written]
