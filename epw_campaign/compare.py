"""The controllers of a campaign side by side: when ``controller.kind`` is a grid quantity,
every draw is run with every controller, so their rows pair up by ``draw``.

- one verdict line per controller (counts, error quantiles, peak |V|, chattering);
- a table of the same figures, and per pair of controllers on how many draws each tracks
  better;
- ``compare.png``: the cumulative distribution of the error and the voltage per controller.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from epw_campaign.spec import Spec
from epw_campaign.table import VERDICTS

KIND = "controller.kind"
COLORS = {"fsmc": "tab:blue", "smc": "tab:orange", "ifsmc": "tab:green"}


def _col(table: pa.Table, name: str) -> np.ndarray:
    return np.asarray(table[name].to_numpy(zero_copy_only=False), float)


def summary(table: pa.Table, spec: Spec) -> dict[str, dict[str, Any]]:
    """Per controller (grid order): verdict counts and the error / voltage / chattering
    figures (error in mm)."""
    kinds = table[KIND].to_pylist()
    verdicts = np.array(table["verdict"].to_pylist())
    err = _col(table, spec.report["error"]) * 1e3
    volt = _col(table, spec.report["voltage"])
    tv = _col(table, spec.report["chattering"])
    out: dict[str, dict[str, Any]] = {}
    for k in dict.fromkeys(kinds):
        idx = np.array([i for i, v in enumerate(kinds) if v == k])
        e = err[idx]
        out[k] = {"runs": len(idx), **{v: int(np.sum(verdicts[idx] == v)) for v in VERDICTS},
                  "e_median": float(np.median(e)), "e_p95": float(np.percentile(e, 95)),
                  "e_max": float(np.max(e)), "v_median": float(np.median(volt[idx])),
                  "tv_median": float(np.median(tv[idx]))}
    return out


def better(table: pa.Table, spec: Spec, a: str, b: str) -> tuple[int, int]:
    """(draws where ``a`` tracks better than ``b``, draws both ran)."""
    kinds = table[KIND].to_pylist()
    draws = table["draw"].to_pylist()
    err = _col(table, spec.report["error"])
    by: dict[tuple[Any, str], float] = {}
    for i, (d, k) in enumerate(zip(draws, kinds)):
        by[(d, k)] = float(err[i])
    both = [d for d in dict.fromkeys(draws) if (d, a) in by and (d, b) in by]
    return sum(by[(d, a)] < by[(d, b)] for d in both), len(both)


def section(table: pa.Table, spec: Spec, out: Path) -> list[str]:
    """The report's comparison section (and ``compare.png``); [] without a controller grid."""
    if KIND not in spec.grid or len(spec.grid[KIND].values) < 2:
        return []
    s = summary(table, spec)
    lines = ["## Controllers side by side", "",
             "Every draw is run with every controller (the same plants and grades).", ""]
    for k, f in s.items():
        lines.append(f"- **{k}**: {f['ok']} ok, {f['out_of_bounds']} out of bounds, "
                     f"{f['unstable']} unstable of {f['runs']}; max |e| median "
                     f"{f['e_median']:.4g} mm (95th percentile {f['e_p95']:.4g} mm), peak |V| "
                     f"median {f['v_median']:.4g} V, TV(v_q) median {f['tv_median']:.4g} V/s.")
    lines += ["", "| controller | ok | out of bounds | unstable | median max \\|e\\| (mm) | "
              "95th pct (mm) | max (mm) | median peak \\|V\\| (V) | median TV(v_q) (V/s) |",
              "|---|---|---|---|---|---|---|---|---|"]
    for k, f in s.items():
        lines.append(f"| {k} | {f['ok']} | {f['out_of_bounds']} | {f['unstable']} | "
                     f"{f['e_median']:.4g} | {f['e_p95']:.4g} | {f['e_max']:.4g} | "
                     f"{f['v_median']:.4g} | {f['tv_median']:.4g} |")
    kinds = list(s)
    pairs = [(a, b) for i, a in enumerate(kinds) for b in kinds[i + 1:]]
    lines += ["", "Draws on which one tracks better than the other (smaller max |e|): "
              + "; ".join(f"{a} {better(table, spec, a, b)[0]}, {b} "
                          f"{better(table, spec, b, a)[0]} of {better(table, spec, a, b)[1]}"
                          for a, b in pairs) + ".", ""]
    _plot(table, spec, out)
    lines += ["![error and voltage per controller](compare.png)", ""]
    return lines


def _plot(table: pa.Table, spec: Spec, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kinds = table[KIND].to_pylist()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, m, scale, unit in ((axes[0], spec.report["error"], 1e3, "mm"),
                               (axes[1], spec.report["voltage"], 1.0, "V")):
        v = _col(table, m) * scale
        for k in dict.fromkeys(kinds):
            x = np.sort(v[[i for i, kk in enumerate(kinds) if kk == k]])
            ax.step(x, np.arange(1, x.size + 1) / x.size, where="post", label=k,
                    color=COLORS.get(k))
        for b in spec.bounds:
            if b.metric == m and b.hi is not None:
                ax.axvline(b.hi * scale, color="k", ls="--", lw=1)
        if m == spec.report["error"]:
            ax.set_xscale("log")
        ax.set_xlabel(f"{m} ({unit})")
        ax.set_ylabel("fraction of draws")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{spec.name}: cumulative distribution per controller")
    fig.tight_layout()
    fig.savefig(out / "compare.png", dpi=110)
    plt.close(fig)
