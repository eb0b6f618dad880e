"""Several analysed runs side by side: one table (ratios to the first run) and overlays."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from epw_analysis.energy import ENERGY_METHOD, ENERGY_ROWS
from epw_analysis.report import format_value, prepare_dir
from epw_analysis.result import AnalysisError, RunAnalysis, clean_json
from epw_sim.metrics import ROWS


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
        cells = [format_value(v) for v in values]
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
    for label, key in ENERGY_ROWS:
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
    return clean_json({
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
    out = prepare_dir(Path(out_dir))
    written: list[Path] = []
    with_data = [r for r in runs if r.samples]
    if figures and with_data:
        from epw_analysis import plots  # matplotlib only when figures are drawn

        written += plots.run_figures(with_data, out)
    md, js = out / "comparison.md", out / "comparison.json"
    try:
        md.write_text(comparison_markdown(runs), encoding="utf-8")
        js.write_text(json.dumps(comparison_json(runs), indent=2) + "\n", encoding="utf-8")
    except OSError as err:
        raise AnalysisError(f"cannot write the comparison into {out}: {err.strerror}") from err
    return [md, js, *written]
