"""``run_batch``: the metrics of many scenarios, batched over lanes and worker processes.

Runs are grouped by :func:`~epw_sil.batch.engine.group_key` (sample grid, sub-steps, e''
filter), each group cut into chunks, each chunk run by :func:`~epw_sil.batch.engine.simulate`
(in a worker process when ``workers`` > 1); a run the batch hands back (the drive stops it
safe) or cannot take (a scenario setting it does not model) is run by :func:`run_one`.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor

from epw_sil.batch import engine
from epw_sil.batch.run_metrics import RunMetrics, run_one
from epw_sil.scenario import Scenario, load_scenario

# The Scenario fields the batch models. A field added later (a sensor model, say) is batched
# only while it has the paper scenario's value (features are off there); else the scalar
# loop runs it.
BATCHED_FIELDS = frozenset({
    "ts", "duration", "trajectory", "steering", "steering_shaper", "grade", "inertia_scale",
    "v_bus_limit", "substeps", "params", "controller", "_source",
})
MAX_CHUNK = 1000  # lanes per batch: beyond this numpy's per-call cost is already amortised
MIN_PARALLEL = 16  # fewer runs than this: no worker processes


@functools.cache
def _paper() -> Scenario:
    return load_scenario()


def batchable(scn: Scenario) -> bool:
    """Whether :func:`engine.simulate` models every setting of ``scn``."""
    paper = _paper()
    return all(getattr(scn, f.name) == getattr(paper, f.name)
               for f in dataclasses.fields(scn) if f.name not in BATCHED_FIELDS)


def _chunks(scns: Sequence[Scenario], parts: int) -> list[list[int]]:
    groups: dict[tuple[object, ...], list[int]] = {}
    for i, s in enumerate(scns):
        if batchable(s):
            groups.setdefault(engine.group_key(s), []).append(i)
    out = []
    for idx in groups.values():
        n_chunks = max(parts, -(-len(idx) // MAX_CHUNK)) if len(idx) >= parts else 1
        size = -(-len(idx) // n_chunks)
        out += [idx[i:i + size] for i in range(0, len(idx), size)]
    return out


def _run_chunk(scns: Sequence[Scenario]) -> list[RunMetrics]:
    """One chunk by the batch, its handed-back runs by the scalar loop."""
    got = engine.simulate(scns)
    return [m if m is not None else run_one(s) for m, s in zip(got, scns)]


def run_batch(scns: Sequence[Scenario], workers: int | None = None) -> list[RunMetrics]:
    """The metrics of every scenario of ``scns``, in order, equal to :func:`run_one` of each
    (to the last bits; ``tests/test_batch.py``). ``workers``: processes (default: one per
    CPU, none for a handful of runs; 1 = in this process)."""
    scns = list(scns)
    if workers is None:
        workers = (os.cpu_count() or 1) if len(scns) >= MIN_PARALLEL else 1
    workers = max(1, min(workers, len(scns) or 1))
    out: list[RunMetrics | None] = [None] * len(scns)
    chunks = _chunks(scns, workers)
    todo = [[scns[i] for i in c] for c in chunks]
    if workers == 1:
        results = map(_run_chunk, todo)
        for c, res in zip(chunks, results):
            for i, m in zip(c, res):
                out[i] = m
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for c, res in zip(chunks, pool.map(_run_chunk, todo)):
                for i, m in zip(c, res):
                    out[i] = m
    for i, s in enumerate(scns):  # what the batch does not model
        if out[i] is None:
            out[i] = run_one(s)
    return out  # type: ignore[return-value]
