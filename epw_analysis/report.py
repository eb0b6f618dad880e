"""The report of one analysed run: terminal summary, Markdown, JSON and figures.

:func:`write_report` writes ``metrics.md``, ``metrics.json`` and (through :mod:`.plots`) the
figures of one :class:`~epw_analysis.result.RunAnalysis`.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from epw_analysis.energy import ENERGY_METHOD, ENERGY_ROWS
from epw_analysis.result import AnalysisError, RunAnalysis
from epw_msgs_py import contract as c
from epw_sim.metrics import ROWS


def format_value(v: float | None, scale: float = 1.0) -> str:
    """``v * scale`` to 6 significant digits, ``n/a`` for None or a non-finite value."""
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
        out.append(f"| {label.replace('|', '&#124;')} | {format_value(r, scale)} | "
                   f"{format_value(lft, scale)} | {unit} |")
    out.append("")
    out += ["## Energy", ""]
    if run.energy is None:
        out += ["n/a: needs both motors' applied voltages and currents.", ""]
    else:
        out += [f"Method: {ENERGY_METHOD}.", "", "| quantity | J |", "|---|---:|"]
        for label, key in ENERGY_ROWS:
            if key in run.energy:
                out.append(f"| {label} | {format_value(run.energy[key])} |")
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


def prepare_dir(out_dir: Path) -> Path:
    """``out_dir``, created if need be; AnalysisError if it cannot be written."""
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
    out = prepare_dir(Path(out_dir))
    written: list[Path] = []
    figs: list[Path] = []
    if figures and (run.samples or run.diagnostics):
        from epw_analysis import plots  # matplotlib only when figures are drawn

        figs = plots.run_figures([run], out) if run.samples else []
        drive = plots.diagnostics_figure(run, out)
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


