"""Loading a bag into a :class:`~epw_analysis.result.RunAnalysis`: :func:`analyze_bag`.

The bag (folder or lone ``.mcap``, read tolerantly through :mod:`epw_bag.reader`)
is streamed once, in bounded memory:

- the messages of one sample (one header stamp) are joined from the contract topics
  (:mod:`.topics`, decoded by :mod:`.decode`) and fed, in stamp order, to the per-sample
  reductions of :mod:`.samples` (metrics exact over every sample; a metric whose topic is
  missing is reported as ``None``; energy in :mod:`.energy`);
- ``/diagnostics`` goes to :mod:`.diagnostics`, the statistics topics to :mod:`.timing`.

Samples are joined by header stamp, never by log time (a recorder logs the receive time,
which in a lockstep SIL is around the ``/clock`` of the sample or the one before); the
steering input ``/epw/steering_angle`` (stamped by its sender's clock, or a headerless
Float64) and a Float64 grade hold their values in log-time order.
Missing or mistyped topics, truncated files and undecodable messages are listed in
:attr:`RunAnalysis.warnings`; a bag with none of the project's topics gives a
:class:`RunAnalysis` whose ``has_project_topics`` is False.
"""

from __future__ import annotations

import os
import time
from heapq import heappop, heappush
from pathlib import Path
from typing import Any, TextIO

from epw_analysis.decode import DECODE_ERRORS, handlers
from epw_analysis.diagnostics import (
    DiagnosticsLog,
    diagnostics_log,
    read_diagnostics,
    recorder_record,
)
from epw_analysis.progress import Progress
from epw_analysis.result import AnalysisError, RunAnalysis
from epw_analysis.samples import SamplePass
from epw_analysis.timing import TimingLog, stats_topics
from epw_analysis.topics import (
    CORE_TOPICS,
    DELTA,
    GRADE_C,
    NCOL,
    OPTIONAL_COLUMNS,
    PROJECT_TOPICS,
    STEER_IN,
)
from epw_bag.errors import BagError
from epw_bag.opener import open_bag
from epw_bag.reader import Bag
from epw_core.validate import positive
from epw_msgs_py import contract as c
from epw_plant.params import EPWParams

MAX_PENDING = 4096
"""Samples waiting for their last message: a recorder logs receive times, and one topic
can be received (so logged) hundreds of samples after another."""

# metrics of MetricsAccumulator.summary() -> topics they need
METRIC_TOPICS: dict[str, tuple[str, ...]] = {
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
    if c.STEERING_STATE in types:
        run.missing.pop(c.STEERING_ANGLE, None)
    elif c.STEERING_ANGLE in types:
        run.missing.pop(c.STEERING_STATE, None)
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
    R = p.R if wheel_radius is None else positive("wheel radius", wheel_radius, unit="m",
                                                    error=AnalysisError)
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
        timing = TimingLog(stats_topics(bag))
        run.recorder = recorder_record(bag)
        diag = diagnostics_log(bag, run.warnings)
        if not types:
            if diag is not None:
                _diagnostics_only(bag, run, diag)
            run.elapsed_s = time.perf_counter() - t_start
            return run
        _stream(bag, run, types, timing, p, buckets, progress, diag)
    run.elapsed_s = time.perf_counter() - t_start
    return run


def _diagnostics_only(bag: Bag, run: RunAnalysis, diag: DiagnosticsLog) -> None:
    """A bag without drive topics: only its /diagnostics."""
    first_error: dict[str, str] = {}
    for _topic, lt, data in bag.messages([c.DIAGNOSTICS]):
        run.messages_read += 1
        read_diagnostics(data, lt, diag, run.decode_errors, first_error)
    for topic, n in run.decode_errors.items():
        run.warnings.append(f"{topic}: {n} message(s) could not be decoded "
                            f"(first: {first_error.get(topic, '?')})")
    run.diagnostics = diag.result()


def _default_label(p: Path) -> str:
    name = p.name if p.is_dir() else p.stem
    return name or str(p)


def _stream(
    bag: Bag, run: RunAnalysis, types: dict[str, str], timing: TimingLog, p: EPWParams,
    buckets: int, progress: bool | TextIO, diag: DiagnosticsLog | None = None,
) -> None:
    st = SamplePass(run, p, buckets)
    decoders = handlers(types)
    # Samples are joined by header stamp, in stamp order whatever order the topics were
    # logged in (a recorder logs receive times).  Core topics must all deliver a stamp for a
    # sample to count; optional stamped ones (grade, steering state, odometry) fill it when
    # they do, else the values of the latest earlier sample that had them.  A sample with
    # its core complete waits for its optional topics until a later sample's core is
    # complete too (a sparse optional topic then does not hold it up for long).
    joined = [t for t, (h, _d) in decoders.items() if h is not None]
    bits = {t: 1 << i for i, t in enumerate(joined)}
    core = sum(bits[t] for t in joined if t in CORE_TOPICS)
    full = sum(bits.values())
    optional = [(bits[t], OPTIONAL_COLUMNS[t]) for t in joined if t not in CORE_TOPICS]
    held_col = {c.GRADE: GRADE_C, c.STEERING_ANGLE: STEER_IN}
    table: dict[str, tuple[int, Any, int]] = {}
    for topic, (h, dec) in decoders.items():
        if h is not None:
            table[topic] = (bits[topic], h, -1)
        else:
            table[topic] = (0, dec, held_col[topic])
    held = [0.0] * NCOL
    held_cols = [col for _t, (_b, _h, col) in table.items() if col >= 0]
    template: list[Any] = [0.0] * NCOL + [0]
    pending: dict[int, list[Any]] = {}  # stamp -> the sample's row (+ topic mask)
    order: list[int] = []  # heap of the pending stamps
    newest = [-1]  # the newest stamp whose core is complete
    errors = run.decode_errors
    first_error: dict[str, str] = {}
    wanted = list(table) + timing.topics + ([c.DIAGNOSTICS] if diag is not None else [])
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
                read_diagnostics(data, _lt, diag, errors, first_error)
            else:
                timing.feed(topic, data, bag.topics[topic].type, errors, first_error)
            continue
        bit, h, col = ent
        try:
            if bit == 0:
                held[col] = h(data)
                continue
            stamp, c0, vals = h(data)
        except DECODE_ERRORS as err:
            errors[topic] = errors.get(topic, 0) + 1
            first_error.setdefault(topic, str(err))
            continue
        slot = pending.get(stamp)
        if slot is None:
            if stamp <= st.last_stamp and not bit & core:
                continue  # an optional topic's message after its sample went out
            slot = pending[stamp] = template.copy()
            heappush(order, stamp)
            if len(pending) > MAX_PENDING:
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
    st.finish()
    _conclude(run, st, types, first_error, timing)
    if diag is not None:
        run.diagnostics = diag.result()


def _conclude(
    run: RunAnalysis, st: SamplePass, types: dict[str, str], first_error: dict[str, str],
    timing: TimingLog,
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
        for key, needs in METRIC_TOPICS.items():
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
    if run.samples:
        run.ref_path_xy = st.ref_path.array()
    run.slope_intervals = st.slope.result()
    run.slope_change_intervals = st.slope_change.result()
    run.steering_intervals = st.steer.result()
    run.steering_change_intervals = st.steer_change.result()
    if st.prev_row is not None:
        last = st.prev_row
        run.final_grade = float(last[GRADE_C]) if c.GRADE in has else None
        if c.STEERING_STATE in has:
            run.final_delta = float(last[DELTA])
        elif c.STEERING_ANGLE in has:
            run.final_delta = float(last[STEER_IN])
    if run.samples > 1 and st.first_row is not None and st.prev_row is not None:
        run.energy = st.energy.result(st.first_row, st.prev_row, has)
    run.realtime = timing.result(run.bag_topics, run.warnings)


