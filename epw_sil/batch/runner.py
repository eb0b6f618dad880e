"""``run_batch``: the metrics of many scenarios (for now: one scalar run each)."""

from __future__ import annotations

from collections.abc import Sequence

from epw_sil.batch.run_metrics import RunMetrics, run_one
from epw_sil.scenario import Scenario


def run_batch(scns: Sequence[Scenario], workers: int | None = None) -> list[RunMetrics]:
    """The metrics of every scenario of ``scns``, in order (equal to :func:`run_one` each)."""
    del workers
    return [run_one(s) for s in scns]
