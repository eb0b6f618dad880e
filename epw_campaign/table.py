"""The campaign's table: one row per run (Parquet through pyarrow).

Columns, in order: ``run`` (index), ``draw`` (random draw; grid points of one draw share it),
one column per varied quantity (its sampled value), every ``RunMetrics`` field, ``verdict``
(``ok`` / ``out_of_bounds`` / ``unstable``) and ``violations`` (the bounds broken, ``; ``-
separated, empty if none).  A run that went unstable keeps its row and its parameters; its
metrics are what the run measured up to the drive's safe stop (a figure that is not finite
would be stored as +inf, never NaN).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from epw_campaign.runner import unstable
from epw_campaign.sampling import Run
from epw_campaign.spec import Bound

VERDICTS = ("ok", "out_of_bounds", "unstable")
RUNS_FILE = "runs.parquet"


def verdict(metrics: dict[str, Any], bounds: Sequence[Bound]) -> tuple[str, str]:
    """(verdict, the violated bounds as text)."""
    if unstable(metrics):
        return "unstable", ""
    broken = [b.text() for b in bounds if not b.holds(metrics[b.metric])]
    return ("out_of_bounds" if broken else "ok"), "; ".join(broken)


def _clean(v: Any) -> Any:
    if isinstance(v, float) and math.isnan(v):
        return math.inf
    return v


def build_table(runs: Sequence[Run], metrics: dict[int, dict[str, Any]],
                bounds: Sequence[Bound]) -> pa.Table:
    """The table of ``runs`` with their ``metrics`` (by run index)."""
    cols: dict[str, list[Any]] = {"run": [r.index for r in runs], "draw": [r.draw for r in runs]}
    for name in runs[0].values if runs else ():
        cols[name] = [r.values[name] for r in runs]
    names = list(metrics[runs[0].index]) if runs else []
    for name in names:
        cols[name] = [_clean(metrics[r.index][name]) for r in runs]
    v = [verdict(metrics[r.index], bounds) for r in runs]
    cols["verdict"] = [x[0] for x in v]
    cols["violations"] = [x[1] for x in v]
    # a column of times that never happened (None) is still a float column
    return pa.table({k: pa.array(v, pa.float64() if all(x is None for x in v) else None)
                     for k, v in cols.items()})


def write(table: pa.Table, out: Path) -> Path:
    path = out / RUNS_FILE
    pq.write_table(table, path)
    return path


def read(path: Path) -> pa.Table:
    return pq.read_table(path)
