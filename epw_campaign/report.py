"""The campaign's report: ``report.md`` and its PNGs, from the table alone.

- the verdicts, the bounds;
- which varied quantity matters most: numeric quantities ranked by the correlation ratio η²
  of the error metric's ranks on them (variance-based, first order; sees U-shaped effects),
  with the Spearman rank correlation beside it (unstable runs at their measured value: ranks
  are robust to their size); each grid quantity also gets a table by value (count of each
  verdict, median and max of error, voltage, chattering);
- ``hist.png``: the distribution of the error and the voltage metric;
- ``scatter.png``: the error against each varied quantity, coloured by verdict;
- the worst runs (by error), each with the command that re-runs it alone;
- with a ``controller.kind`` grid, the controllers side by side (``compare``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
from scipy import stats

from epw_campaign import compare
from epw_campaign.sampling import column
from epw_campaign.spec import Spec
from epw_campaign.table import VERDICTS

N_BINS = 10
COLORS = {"ok": "tab:green", "out_of_bounds": "tab:orange", "unstable": "tab:red"}
N_WORST = 10


def unit(metric: str) -> tuple[float, str]:
    """Display scale and unit of a metric, from its name's suffix (m -> mm)."""
    if metric.endswith("_m"):
        return 1e3, "mm"
    if metric.startswith("tv_"):
        return 1.0, "V/s"
    if metric.endswith("_v"):
        return 1.0, "V"
    if metric.endswith("_t"):
        return 1.0, "s"
    return 1.0, ""


def label(metric: str) -> str:
    s, u = unit(metric)
    return f"{metric} ({u})" if u else metric


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "inf" if math.isinf(v) else f"{v:.4g}"
    return str(v)


def _md_table(head: list[str], rows: list[list[Any]]) -> list[str]:
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(_fmt(v) for v in r) + " |" for r in rows]
    return out


def _numeric(col: np.ndarray) -> bool:
    return col.dtype.kind in "iuf"


def _spearman(x: np.ndarray, y: np.ndarray) -> float:
    if len(x) < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return math.nan
    return float(stats.spearmanr(x, y).statistic)


def _eta2(x: np.ndarray, y: np.ndarray, grid: bool) -> float:
    """Correlation ratio of the ranks of ``y`` on ``x``: the share of their variance that the
    mean of y given x explains (x in ``N_BINS`` equal-count bins, or by value for a grid); a
    first-order, variance-based sensitivity that also sees a U-shaped effect."""
    n = len(x)
    if n < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return math.nan
    r = stats.rankdata(y)
    if grid:
        labels = np.unique(x, return_inverse=True)[1]
    else:
        nb = max(2, min(N_BINS, n // 5))
        labels = np.minimum((stats.rankdata(x, method="ordinal") - 1) * nb // n, nb - 1)
    total = float(np.sum((r - r.mean()) ** 2))
    between = sum(float(np.sum(labels == b)) * (float(r[labels == b].mean()) - r.mean()) ** 2
                  for b in np.unique(labels))
    return between / total


Sens = tuple[str, float, float, dict[tuple, float]]


def sensitivity(table: pa.Table, spec: Spec, metric: str) -> list[Sens]:
    """Numeric varied columns by their correlation ratio η² with ``metric`` (largest first;
    NaN: constant): (column, η², Spearman ρ, ρ by grid point).  A random quantity's figures
    are means over the grid points (the grid's values held fixed, so that a controller grid
    neither masks nor fakes them; its ρ the mean |ρ|); a grid quantity's are over all runs."""
    y = np.asarray(table[metric].to_numpy(zero_copy_only=False), float)
    fin = np.isfinite(y)
    y = np.where(fin, y, (np.max(y[fin]) * 10 if fin.any() else 0.0))
    grid_cols = [column(q, d) for q, d in spec.grid.items()]
    keys = list(zip(*(table[c].to_pylist() for c in grid_cols))) if grid_cols else \
        [()] * table.num_rows
    groups: dict[tuple, list[int]] = {}
    for i, k in enumerate(keys):
        groups.setdefault(k, []).append(i)
    out: list[Sens] = []
    for q, d in spec.vary.items():
        c = column(q, d)
        x = table[c].to_numpy(zero_copy_only=False)
        if not _numeric(x):
            continue
        if d.kind == "grid":
            r = _spearman(x, y)
            out.append((c, _eta2(x, y, True), r, {(): r}))
            continue
        per = {k: _spearman(x[idx], y[idx]) for k, idx in groups.items()}
        rho = [abs(r) for r in per.values() if math.isfinite(r)]
        eta = [e for e in (_eta2(x[idx], y[idx], False) for idx in groups.values())
               if math.isfinite(e)]
        out.append((c, float(np.mean(eta)) if eta else math.nan,
                    float(np.mean(rho)) if rho else math.nan, per))
    return sorted(out, key=lambda t: -t[1] if math.isfinite(t[1]) else 1.0)


def by_value(table: pa.Table, param: str, metrics: list[str]) -> list[list[Any]]:
    """Rows per value of a grid column: value, n, count per verdict, median/max per metric."""
    x = table[param].to_pylist()
    verdicts = table["verdict"].to_pylist()
    cols = {m: np.asarray(table[m].to_numpy(zero_copy_only=False), float) for m in metrics}
    rows = []
    for val in dict.fromkeys(x):
        idx = [i for i, v in enumerate(x) if v == val]
        row: list[Any] = [val, len(idx)] + [sum(verdicts[i] == v for i in idx) for v in VERDICTS]
        for m in metrics:
            s, _ = unit(m)
            vals = cols[m][idx] * s
            row += [float(np.median(vals)), float(np.max(vals))]
        rows.append(row)
    return rows


def _null_eta2(n_rows: int, spec: Spec) -> float:
    """Expected η² of a quantity without effect: (bins - 1) / (runs per grid point - 1)."""
    n_points = max(1, n_rows // max(1, spec.runs))
    n = max(2, n_rows // n_points)
    nb = max(2, min(N_BINS, n // 5))
    return (nb - 1) / max(1, n - 1)


def _wide(v: np.ndarray) -> bool:
    """Values over more than two decades (and all > 0): plotted on a log axis."""
    return bool(v.size) and float(v.min()) > 0 and float(v.max()) / float(v.min()) > 100


def _plots(table: pa.Table, spec: Spec, params: list[str], out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    err, volt = spec.report["error"], spec.report["voltage"]
    verdicts = np.array(table["verdict"].to_pylist())
    files = []
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, m in zip(axes, (err, volt)):
        s, _ = unit(m)
        v = np.asarray(table[m].to_numpy(zero_copy_only=False), float) * s
        fin = np.isfinite(v)
        bins: Any = 30
        if _wide(v[fin]):  # log bins over decades (a diverged run beside mm-level ones)
            bins = np.geomspace(v[fin].min(), v[fin].max(), 31)
            ax.set_xscale("log")
        ax.hist([v[fin & (verdicts == k)] for k in VERDICTS], bins=bins, stacked=True,
                color=[COLORS[k] for k in VERDICTS], label=list(VERDICTS))
        ax.set_xlabel(label(m))
        ax.set_ylabel("runs")
        for b in spec.bounds:
            for lim in (b.lo, b.hi):
                if b.metric == m and lim is not None:
                    ax.axvline(lim * s, color="k", ls="--", lw=1)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{spec.name}: {table.num_rows} runs")
    fig.tight_layout()
    fig.savefig(out / "hist.png", dpi=110)
    plt.close(fig)
    files.append("hist.png")
    if params:
        n = len(params)
        ncol = min(n, 3)
        nrow = math.ceil(n / ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.4 * nrow), squeeze=False)
        s, _ = unit(err)
        y = np.asarray(table[err].to_numpy(zero_copy_only=False), float) * s
        logy = _wide(y[np.isfinite(y)])
        for ax, p in zip(axes.flat, params):
            x = table[p].to_numpy(zero_copy_only=False)
            if not _numeric(x):
                cats = list(dict.fromkeys(x.tolist()))
                x = np.array([cats.index(v) for v in x.tolist()], float)
                ax.set_xticks(range(len(cats)), cats)
            for k in VERDICTS:
                sel = verdicts == k
                if sel.any():
                    ax.scatter(x[sel], y[sel], s=10, color=COLORS[k], label=k)
            ax.set_xlabel(p)
            ax.set_ylabel(label(err))
            if logy:
                ax.set_yscale("log")
        for ax in list(axes.flat)[n:]:
            ax.axis("off")
        axes.flat[0].legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "scatter.png", dpi=110)
        plt.close(fig)
        files.append("scatter.png")
    return files


def write_report(table: pa.Table, spec: Spec, out: Path, rerun: str) -> Path:
    """``out/report.md`` and its PNGs; ``rerun`` is the command prefix that re-runs one row
    (``--only N --out DIR`` is appended)."""
    params = [c for c in table.column_names
              if c not in ("run", "draw", "verdict", "violations")][: len(spec.vary)]
    err, volt, chat = spec.report["error"], spec.report["voltage"], spec.report["chattering"]
    verdicts = table["verdict"].to_pylist()
    lines = [f"# Campaign `{spec.name}`", ""]
    if spec.description:
        lines += [spec.description.strip(), ""]
    lines += [f"{table.num_rows} runs ({spec.runs} draws, seed {spec.seed}); "
              + ", ".join(f"{k}: {verdicts.count(k)}" for k in VERDICTS) + ".", ""]
    if spec.bounds:
        lines += ["Bounds: " + "; ".join(b.text() for b in spec.bounds) + ".", ""]
    lines += ["Varied: " + ", ".join(f"`{q}` `{json.dumps(d.as_yaml())}`"
                                     for q, d in spec.vary.items()), ""]
    sens = sensitivity(table, spec, err)
    if sens:
        lines += ["## Which parameter matters most", "",
                  f"Ranked by the correlation ratio η² of the ranks of `{err}` on each numeric "
                  f"varied quantity (the share of their variance explained by the quantity, "
                  f"in {N_BINS} equal-count bins, or by value for a grid: a first-order "
                  "variance-based sensitivity, which also sees an effect that is not "
                  "monotonic), beside the Spearman rank correlation ρ (monotonic effects "
                  "only). A random quantity's figures are the mean over the grid points "
                  "(its ρ the mean \\|ρ\\|); unstable runs count at their measured value. "
                  f"With {table.num_rows} runs, η² of an irrelevant quantity is about "
                  f"{_null_eta2(table.num_rows, spec):.2f} (bins of noise).", ""]
        rows = []
        for p, eta, r, per in sens:
            txt = ", ".join(("" if k == () else "/".join(map(str, k)) + ": ")
                            + (f"{v:+.2f}" if math.isfinite(v) else "n/a")
                            for k, v in per.items())
            rows.append([p, eta, r, txt])
        lines += _md_table(["quantity", "η²", "ρ", "ρ (by grid point)"], rows)
        lines.append("")
    shown = [m for m in (err, volt, chat) if m in table.column_names]
    for q, d in spec.grid.items():
        p = params[list(spec.vary).index(q)]
        if len(d.values) < 2:
            continue
        head = [p, "runs", *VERDICTS]
        for m in shown:
            head += [f"median {label(m)}", f"max {label(m)}"]
        lines += [f"## By `{p}`", ""] + _md_table(head, by_value(table, p, shown)) + [""]
    lines += compare.section(table, spec, out)
    files = _plots(table, spec, params, out)
    lines += ["## Distribution", "", f"![distribution of {err} and {volt}](hist.png)", ""]
    if "scatter.png" in files:
        lines += ["## Error against each varied quantity", "",
                  f"![{err} against each varied quantity](scatter.png)", ""]
    e = np.asarray(table[err].to_numpy(zero_copy_only=False), float)
    order = sorted(range(table.num_rows), key=lambda i: (verdicts[i] != "unstable", -e[i]))
    rows = []
    for i in order[:N_WORST]:
        row = table.slice(i, 1).to_pylist()[0]
        rows.append([row["run"], *(row[p] for p in params),
                     *(row[m] * unit(m)[0] for m in shown), row["verdict"]])
    lines += ["## Worst runs", "", f"By `{err}` (unstable first). Re-run one alone: "
              f"`{rerun} --only N --out DIR` (FOLDER: this report's folder, whose "
              "spec.yaml holds the seed and the draws; it also writes the row's scenario "
              "file and prints the `scripts/simulate.py` command).", ""]
    lines += _md_table(["run", *params, *(label(m) for m in shown), "verdict"], rows)
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
