"""The fault drill's report: its Markdown table, the failed checks, strict JSON (pure)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def format_table(rows: Sequence[Any]) -> str:
    """The Markdown table: fault | time to detect | outcome | messages lost | exit code |
    verdict."""
    out = ["| fault | time to detect | outcome | messages lost | exit code | verdict |",
           "|---|---|---|---|---|---|"]
    for r in rows:
        out.append("| " + " | ".join(_cell(x) for x in (
            r.fault, r.detect, r.outcome, r.lost, r.exit, r.verdict)) + " |")
    return "\n".join(out)


def format_failures(rows: Sequence[Any]) -> str:
    """The failed checks of every FAIL row (empty if none)."""
    lines = []
    for r in rows:
        bad = [t for ok, t in r.checks if not ok]
        if bad:
            lines.append(f"- {r.fault}: " + "; ".join(bad))
    return "\n".join(lines)


def jsonable(v: Any) -> Any:
    """``v`` with non-finite floats as strings (strict JSON) and tuples as lists."""
    if isinstance(v, float) and not math.isfinite(v):
        return repr(v)
    if isinstance(v, Mapping):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, set)):
        return [jsonable(x) for x in v]
    return v
