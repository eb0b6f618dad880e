"""Figures of one or several analysed runs: the paper's Figures 5 to 15, the path and the scene.

The scene (``scene.png``) is the 3D view's picture from above, to scale: the chair's outline
(body and wheels sized from Table 1, :func:`epw_plant.scene.chair_outline`) along its path, the
path (``/epw/odom``) and the reference path (the pose the reference wheel speeds drive).

Matplotlib's object API on the Agg canvas (no pyplot, no global backend switch).  Each time
figure has one panel per wheel (right above left), the series drawn from the runs' min/max
envelopes, the first run's slope and steering intervals shaded (light: grade or steering
angle non-zero; darker: changing).  With one run the wheels are told apart by colour (right
blue, left red); with several, colours are runs and the panels tell the wheels.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from epw_analysis.diagnostics import LEVEL_NAMES, TRACKED_KEYS
from epw_analysis.result import RunAnalysis
from epw_analysis.topics import SERIES_INDEX
from epw_msgs_py import contract as c
from epw_plant.params import EPWParams
from epw_plant.scene import ChairShape, chair_outline

__all__ = ["run_figures", "diagnostics_figure", "drive_node", "scene_figure", "FIGURES"]

DPI = 110
WHEEL_COLOURS = {"r": "tab:blue", "l": "tab:red"}
RUN_COLOURS = ("tab:blue", "tab:red", "tab:purple", "black", "tab:brown", "tab:pink",
               "tab:olive", "tab:cyan")  # not orange or green: those shade slope and steering
LINESTYLES = ("-", "--", "-.", ":")
SLOPE_COLOUR = "tab:orange"
STEER_COLOUR = "tab:green"

# file stem, paper figure title, series stem, y label, reference series stem (or None)
FIGURES: tuple[tuple[str, str, str, str, str | None], ...] = (
    ("fig06_displacement", "Fig. 6 - Displacement of the right/left wheel", "S",
     "displacement S (m)", "Sref"),
    ("fig07_velocity", "Fig. 7 - Velocity of the right/left wheel", "v",
     "velocity dS/dt (m/s)", "vref"),
    ("fig08_displacement_error", "Fig. 8 - Displacement error of the right/left wheel",
     "e", "S - S_ref (mm)", None),
    ("fig09_velocity_error", "Fig. 9 - Velocity error of the right/left wheel", "ev",
     "dS/dt - dS_ref/dt (mm/s)", None),
    ("fig10_cem", "Fig. 10 - Electromagnetic torque of the right/left motor", "cem",
     "Cem (N·m)", None),
    ("fig11_iq", "Fig. 11 - q-axis stator current of the right/left motor", "iq",
     "Iq (A)", None),
    ("fig12_id", "Fig. 12 - d-axis stator current of the right/left motor", "id",
     "Id (A)", None),
    ("fig13_vd", "Fig. 13 - d-axis stator voltage of the right/left motor", "vd",
     "Vd (V)", None),
    ("fig14_vq", "Fig. 14 - q-axis stator voltage of the right/left motor", "vq",
     "Vq (V)", None),
    ("fig15_vmag", "Fig. 15 - Voltage feeding |V| of the right/left motor", "vm",
     "|V| = sqrt(Vd² + Vq²) (V)", None),
)

# series stem -> the topics it comes from (a figure is skipped when one is missing)
_WS, _REF, _MS = c.WHEEL_STATES, c.WHEEL_REFERENCE, c.MOTOR_STATES
_CUR = (c.RIGHT_MOTOR_CURRENT, c.LEFT_MOTOR_CURRENT)
_VOLT = (c.RIGHT_MOTOR_VOLTAGE, c.LEFT_MOTOR_VOLTAGE)
_SOURCES = {
    "S": (_WS,), "v": (_WS,), "Sref": (_REF,), "vref": (_REF,), "aref": (_REF,),
    "e": (_WS, _REF), "ev": (_WS, _REF), "cem": (_MS,),
    "iq": _CUR, "id": _CUR, "vd": _VOLT, "vq": _VOLT, "vm": _VOLT,
}


def _has(run: RunAnalysis, stem: str) -> bool:
    return all(t in run.has for t in _SOURCES.get(stem, ()))


def _new_figure(rows: int, height: float) -> tuple[Figure, list]:
    fig = Figure(figsize=(10.5, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    return fig, list(axes)


def _shade(ax, run: RunAnalysis) -> list[Patch]:
    """Shade where the grade and the steering angle change (full height) and mark where they
    are non-zero (thin strips along the top); returns legend handles."""
    handles = []
    for iv, colour, y0, y1 in ((run.slope_intervals, SLOPE_COLOUR, 0.975, 1.0),
                               (run.steering_intervals, STEER_COLOUR, 0.95, 0.975)):
        for a, b in iv:
            ax.axvspan(a, b, ymin=y0, ymax=y1, color=colour, alpha=0.6, lw=0, zorder=0)
    for iv, colour in ((run.slope_change_intervals, SLOPE_COLOUR),
                       (run.steering_change_intervals, STEER_COLOUR)):
        for a, b in iv:
            ax.axvspan(a, b, color=colour, alpha=0.2, lw=0, zorder=0)
    if run.slope_change_intervals or run.slope_intervals:
        g = f" (to {run.final_grade * 100:.3g} %)" if run.final_grade is not None else ""
        handles.append(Patch(color=SLOPE_COLOUR, alpha=0.25, label=f"grade changing{g}"))
        if run.slope_intervals:
            handles.append(Patch(color=SLOPE_COLOUR, alpha=0.6, label="top strip: on a grade"))
    if run.steering_change_intervals or run.steering_intervals:
        d = (f" (to {math.degrees(run.final_delta):.3g}°)"
             if run.final_delta is not None else "")
        handles.append(Patch(color=STEER_COLOUR, alpha=0.25,
                             label=f"steering angle changing{d}"))
        if run.steering_intervals:
            handles.append(Patch(color=STEER_COLOUR, alpha=0.6,
                                 label="top strip: steering angle ≠ 0"))
    return handles


def _line(ax, run: RunAnalysis, name: str, **kw) -> None:
    assert run.envelope is not None
    t, y = run.envelope.points(SERIES_INDEX[name])
    ax.plot(t, y, **kw)


def _subtitle(runs: Sequence[RunAnalysis]) -> str:
    if len(runs) == 1:
        r = runs[0]
        return f"{r.label} ({r.path})"
    return "overlay: " + ", ".join(r.label for r in runs)


def _finish(fig: Figure, axes: list, runs: Sequence[RunAnalysis], title: str,
            extra: list, path: Path) -> Path:
    axes[-1].set_xlabel("time t (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.margins(x=0, y=0.1)  # headroom for the strips along the top
    fig.suptitle(f"{title}\n{_subtitle(runs)}", fontsize=11)
    handles, labels = axes[0].get_legend_handles_labels()
    handles += extra
    labels += [h.get_label() for h in extra]
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncol=min(len(handles), 4),
                   fontsize=8, frameon=False)
    fig.savefig(path)
    return path


def _wheel_figure(runs: Sequence[RunAnalysis], out: Path, stem: str, title: str,
                  series: str, ylabel: str, ref: str | None) -> Path:
    fig, axes = _new_figure(2, 6.2)
    extra = _shade(axes[0], runs[0])
    _shade(axes[1], runs[0])
    single = len(runs) == 1
    part = "wheel" if series in ("S", "v", "e", "ev") else "motor"
    what = ", measured" if ref is not None else ""
    for ax, side, wheel in ((axes[0], "r", "right"), (axes[1], "l", "left")):
        for i, run in enumerate(runs):
            colour = WHEEL_COLOURS[side] if single else RUN_COLOURS[i % len(RUN_COLOURS)]
            label = f"{wheel} {part}{what}" if single else run.label
            # earlier runs on top, each with its own dash so coinciding runs stay visible
            _line(ax, run, f"{series}_{side}", color=colour, lw=1.0 + 0.4 * (i == 0),
                  ls=LINESTYLES[i % len(LINESTYLES)], zorder=10 - i,
                  label=label if (single or side == "r") else None)
        if ref is not None and _has(runs[0], ref):
            _line(ax, runs[0], f"{ref}_{side}", color="black", lw=0.9, ls="--",
                  label="reference" if side == "r" else None)
        ax.set_ylabel(ylabel)
        ax.set_title(f"{wheel} {part}", fontsize=9, loc="left")
    if single:  # the left panel's own legend entry
        extra = [*axes[1].get_legend_handles_labels()[0], *extra]
    return _finish(fig, axes, runs, title, extra, out / f"{stem}.png")


def _reference_figure(runs: Sequence[RunAnalysis], out: Path) -> Path:
    fig, axes = _new_figure(4, 8.5)
    extra = _shade(axes[0], runs[0])
    for ax in axes[1:]:
        _shade(ax, runs[0])
    single = len(runs) == 1
    panels = (("Sref", "S_ref (m)", "(a) displacement"), ("vref", "dS_ref/dt (m/s)",
              "(b) velocity"), ("aref", "d²S_ref/dt² (m/s²)", "(c) acceleration"))
    for ax, (name, ylabel, sub) in zip(axes, panels):
        for i, run in enumerate(runs):
            for side, wheel, ls in (("r", "right", "-"), ("l", "left", "--")):
                colour = WHEEL_COLOURS[side] if single else RUN_COLOURS[i % len(RUN_COLOURS)]
                label = (f"{wheel} wheel" if single else f"{run.label}, {wheel}")
                _line(ax, run, f"{name}_{side}", color=colour, lw=1.0, ls=ls,
                      label=label if ax is axes[0] else None)
        ax.set_ylabel(ylabel)
        ax.set_title(sub, fontsize=9, loc="left")
    for i, run in enumerate(runs):
        _line(axes[3], run, "dSref", color="black" if single else RUN_COLOURS[i % 8], lw=1.0)
    axes[3].set_ylabel("S_ref,l - S_ref,r (mm)")
    axes[3].set_title("(d) left minus right reference (the turn)", fontsize=9, loc="left")
    return _finish(fig, axes, runs, "Fig. 5 - Reference trajectories of the right/left wheel",
                   extra, out / "fig05_reference.png")


def _path_figure(runs: Sequence[RunAnalysis], out: Path) -> Path | None:
    paths = [(r, r.path_xy) for r in runs if r.path_xy is not None and len(r.path_xy)]
    if not paths:
        return None
    fig = Figure(figsize=(10.5, 5.0), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    lateral = max(float(np.ptp(p[:, 2])) for _r, p in paths)
    mm = lateral < 0.5
    scale = 1e3 if mm else 1.0
    for i, (run, p) in enumerate(paths):
        colour = "black" if len(paths) == 1 else RUN_COLOURS[i % len(RUN_COLOURS)]
        ax.plot(p[:, 1], p[:, 2] * scale, color=colour, lw=1.2, label=run.label)
        ax.plot(p[0, 1], p[0, 2] * scale, "o", color=colour, ms=5)
        ax.plot(p[-1, 1], p[-1, 2] * scale, "s", color=colour, ms=5)
        for iv, col, name in ((run.steering_change_intervals, STEER_COLOUR, "steering changing"),
                              (run.slope_change_intervals, SLOPE_COLOUR, "grade changing")):
            for k, (a, b) in enumerate(iv):
                sel = (p[:, 0] >= a) & (p[:, 0] <= b)
                if np.any(sel):
                    ax.plot(p[sel, 1], p[sel, 2] * scale, color=col, lw=4, alpha=0.5,
                            label=name if (i == 0 and k == 0) else None, zorder=0)
    ax.set_xlabel("x (m, odom frame, forward)")
    ax.set_ylabel("y (mm, left)" if mm else "y (m, left)")
    if not mm:
        ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    note = " (y exaggerated: not to scale)" if mm else ""
    fig.suptitle(f"Path of the chair in the plane, /epw/odom{note}\n{_subtitle(runs)}"
                 "\n(circle: start, square: end)", fontsize=11)
    ax.legend(fontsize=8, loc="best")
    path = out / "path.png"
    fig.savefig(path)
    return path


SCENE_EVERY_S = 2.0  # s of the run between two chair outlines in the scene figure


def scene_figure(runs: Sequence[RunAnalysis], out: Path,
                 params: EPWParams | None = None) -> Path | None:
    """``scene.png``: from above, to scale, each run's path and reference path, and the
    first run's chair every SCENE_EVERY_S and at the end; None without odometry."""
    paths = [r for r in runs if r.path_xy is not None and len(r.path_xy)]
    if not paths:
        return None
    shape = ChairShape.of(params or EPWParams())
    fig = Figure(figsize=(10.5, 5.0), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for i, run in enumerate(paths):
        p = run.path_xy
        assert p is not None
        colour = "black" if len(paths) == 1 else RUN_COLOURS[i % len(RUN_COLOURS)]
        suffix = "" if len(paths) == 1 else f" ({run.label})"
        ref = run.ref_path_xy
        if ref is not None and len(ref):
            ax.plot(ref[:, 1], ref[:, 2], color="tab:orange", lw=2.0, ls="--",
                    label=f"reference path{suffix}", zorder=1)
        ax.plot(p[:, 1], p[:, 2], color=colour, lw=1.0, label=f"path{suffix}", zorder=2)
        if i:
            continue
        t = p[:, 0]
        marks = np.arange(t[0], t[-1] - 0.75 * SCENE_EVERY_S, SCENE_EVERY_S)  # (+ the end)
        rows = [int(np.searchsorted(t, m)) for m in marks] + [len(t) - 1]
        for k, j in enumerate(dict.fromkeys(min(r, len(t) - 1) for r in rows)):
            x, y, yaw = p[j, 1], p[j, 2], p[j, 3] if p.shape[1] > 3 else 0.0
            body, *wheels = chair_outline(shape, x, y, yaw)
            bx, by = zip(*body)
            ax.fill(bx, by, color="tab:blue", alpha=0.35, lw=0.8, ec="tab:blue", zorder=3,
                    label="chair (Table 1: l, L, R)" if k == 0 else None)
            for wheel in wheels:
                wx, wy = zip(*wheel)
                ax.fill(wx, wy, color="black", zorder=4)
            ax.annotate(f"{t[j]:.1f} s", (x, y), xytext=(0, 14), textcoords="offset points",
                        ha="center", fontsize=7)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m, odom frame)")
    ax.set_ylabel("y (m, odom frame, left)")
    ax.grid(True, alpha=0.3)
    fig.suptitle(f"Scene from above, to scale: the chair, its path and the reference path\n"
                 f"{_subtitle(runs)}", fontsize=11)
    ax.legend(fontsize=8, loc="best")
    path = out / "scene.png"
    fig.savefig(path)
    return path


def run_figures(runs: Sequence[RunAnalysis], out: Path) -> list[Path]:
    """Write every figure the runs have data for into ``out``; returns the files."""
    runs = [r for r in runs if r.envelope is not None]
    if not runs:
        return []
    written: list[Path] = []
    if all(_has(r, "Sref") for r in runs):
        written.append(_reference_figure(runs, out))
    for stem, title, series, ylabel, ref in FIGURES:
        usable = [r for r in runs if _has(r, series)]
        if usable:
            written.append(_wheel_figure(usable, out, stem, title, series, ylabel, ref))
    for figure in (_path_figure, scene_figure):
        p = figure(runs, out)
        if p is not None:
            written.append(p)
    return written


def drive_node(run: RunAnalysis) -> str | None:
    """The status name whose drive state / brake is drawn: the first with those values,
    a name with "plant" in it first; None if no node reports them."""
    nodes = (run.diagnostics or {}).get("nodes") or {}
    with_series = [n for n, d in nodes.items() if d.get("series")]
    plant = [n for n in with_series if "plant" in n]
    return (plant or with_series or [None])[0]


def _steps(ax, points: list, t_end: float, colour: str) -> None:
    """A categorical step line of (t, value) changes held to ``t_end``."""
    cats: list[str] = []
    for _t, v in points:
        if v not in cats:
            cats.append(v)
    t = [float(p[0]) for p in points] + [t_end]
    y = [cats.index(p[1]) for p in points]
    ax.step(t, [*y, y[-1]], where="post", color=colour, lw=1.6)
    ax.set_yticks(range(len(cats)), cats)
    ax.set_ylim(-0.5, len(cats) - 0.5)


def diagnostics_figure(run: RunAnalysis, out: Path) -> Path | None:
    """``drive_state.png``: the plant's drive state, brake and diagnostic level over log
    time, from ``/diagnostics``; None when no node reports a drive state or brake."""
    name = drive_node(run)
    if name is None:
        return None
    node = run.diagnostics["nodes"][name]  # type: ignore[index]
    keys = [k for k in TRACKED_KEYS if node["series"].get(k)]
    fig, axes = _new_figure(len(keys) + 1, 1.9 * (len(keys) + 1) + 1.2)
    t_end = float(node["last_log_time_s"])
    if run.t_end_s is not None:
        t_end = max(t_end, run.t_end_s)
    for ax, key, colour in zip(axes, keys, ("tab:blue", "tab:red")):
        _steps(ax, node["series"][key], t_end, colour)
        ax.set_ylabel(key)
    ax = axes[-1]
    tr = node["transitions"]
    t = [x["log_time_s"] for x in tr] + [t_end]
    lv = [x["level"] for x in tr]
    ax.step(t, [*lv, lv[-1]], where="post", color="black", lw=1.4)
    top = max(2, max(lv))
    ax.set_yticks(range(top + 1), [LEVEL_NAMES.get(i, str(i)) for i in range(top + 1)])
    ax.set_ylim(-0.3, top + 0.3)
    ax.set_ylabel("level")
    axes[-1].set_xlabel("log time (s)")
    for a in axes:
        a.grid(True, alpha=0.3)
    fig.suptitle(f"Drive state of {name} ({c.DIAGNOSTICS})\n{_subtitle([run])}", fontsize=11)
    path = out / "drive_state.png"
    fig.savefig(path)
    return path
