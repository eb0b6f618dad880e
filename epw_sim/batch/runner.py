"""``run_batch``: the metrics of many scenarios, batched over lanes and worker processes.

Runs are grouped by :func:`~epw_sim.batch.engine.group_key` (sample grid, sub-steps, e''
filter), each group cut into chunks, each chunk run by :func:`~epw_sim.batch.engine.simulate`
(in a worker process when ``workers`` > 1); a run the batch hands back (the drive stops it
safe) or cannot take (a scenario setting it does not model) is run by :func:`run_one`.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed

from epw_sim.batch import engine
from epw_sim.batch.run_metrics import RunMetrics, run_one
from epw_sim.scenario import Scenario, load_scenario

# The Scenario fields the batch models (``model``: the controller side's nominal Table 1
# where a scenario has one apart from the plant's truth, read through controller_config and
# trajectory_config). A field added later (a sensor model, say) is batched only while it has
# the paper scenario's value (features are off there); else the scalar loop runs it. The same
# for the controller's tunables.
BATCHED_FIELDS = frozenset({
    "ts", "duration", "trajectory", "steering", "steering_shaper", "grade", "inertia_scale",
    "v_bus_limit", "substeps", "params", "model", "controller", "_source",
})
BATCHED_CONTROLLER = frozenset({
    "kind", "k_right", "k_left", "smc_gain", "fuzzy_sigma_max", "fuzzy_u_max",
    "accel_filter_tau", "integral_gain", "integral_limit", "v_inverter",
    "ifsmc_u_max", "ifsmc_decoupling", "ifsmc_id_gain",
})
MAX_CHUNK = 1000  # lanes per batch: beyond this numpy's per-call cost is already amortised
MAX_REF_BYTES = 128 * 2**20  # the tabulated references of one batch (8 floats a sample each)
MIN_PARALLEL = 16  # fewer runs than this: no worker processes
# Fewer lanes than this: the scalar loop is cheaper. CPU per sample measured side by side:
# a batch costs 0.68 ms for 1 lane, 0.65 ms for 10, 1.16 ms for 500 (2.3 µs a lane); run_one
# 0.18 ms (the machine loaded: both about 3x their quiet figures).
MIN_LANES = 4


@functools.cache
def _paper() -> Scenario:
    return load_scenario()


def batchable(scn: Scenario) -> bool:
    """Whether :func:`engine.simulate` models every setting of ``scn``."""
    paper = _paper()
    return (all(getattr(scn, f.name) == getattr(paper, f.name)
                for f in dataclasses.fields(scn) if f.name not in BATCHED_FIELDS)
            and all(getattr(scn.controller, f.name) == getattr(paper.controller, f.name)
                    for f in dataclasses.fields(scn.controller)
                    if f.name not in BATCHED_CONTROLLER))


def _chunks(scns: Sequence[Scenario], parts: int, max_chunk: int = MAX_CHUNK
            ) -> list[list[int]]:
    """The batchable runs' indices cut into batches: by group, at least ``parts`` a group
    (one per worker), at most ``max_chunk`` lanes and MAX_REF_BYTES of tabulated references
    each (runs that share a reference kept together)."""
    groups: dict[tuple[object, ...], list[int]] = {}
    for i, s in enumerate(scns):
        if batchable(s):
            groups.setdefault(engine.group_key(s), []).append(i)
    out = []
    for idx in groups.values():
        keys = {i: engine.reference_key(scns[i]) for i in idx}
        first = {k: j for j, k in reversed(list(enumerate(keys.values())))}
        idx = sorted(idx, key=lambda i: first[keys[i]])
        max_refs = max(1, MAX_REF_BYTES // ((scns[idx[0]].n_steps + 1) * 8 * 8))
        n_chunks = max(parts, -(-len(idx) // max_chunk)) if len(idx) >= parts else 1
        size = -(-len(idx) // n_chunks)
        chunk: list[int] = []
        refs: set[object] = set()
        for i in idx:
            if len(chunk) == size or (keys[i] not in refs and len(refs) == max_refs):
                out.append(chunk)
                chunk, refs = [], set()
            chunk.append(i)
            refs.add(keys[i])
        out.append(chunk)
    return out


def _run_chunk(scns: Sequence[Scenario]) -> list[RunMetrics]:
    """One chunk by the batch, its handed-back runs by the scalar loop."""
    if len(scns) < MIN_LANES:
        return [run_one(s) for s in scns]
    got = engine.simulate(scns)
    return [m if m is not None else run_one(s) for m, s in zip(got, scns)]


def run_batch(scns: Sequence[Scenario], workers: int | None = None,
              on_done: Callable[[int], None] | None = None,
              max_chunk: int | None = None) -> list[RunMetrics]:
    """The metrics of every scenario of ``scns``, in order, equal to :func:`run_one` of each
    (to the last bit but for |V|'s, and to about 1e-13 where many distinct steerings share a
    batch; ``tests/test_batch.py``). ``workers``: processes (default: one per
    CPU, none for a handful of runs; 1 = in this process). ``on_done(n)`` is called in this
    process each time n more runs are finished (for a progress bar); ``max_chunk`` caps the
    lanes of a batch (smaller batches report progress more often, at some speed)."""
    scns = list(scns)
    if workers is None:
        workers = (os.cpu_count() or 1) if len(scns) >= MIN_PARALLEL else 1
    workers = max(1, min(workers, len(scns) or 1))
    out: list[RunMetrics | None] = [None] * len(scns)
    chunks = _chunks(scns, workers, max_chunk or MAX_CHUNK)

    def take(c: list[int], res: list[RunMetrics]) -> None:
        for i, m in zip(c, res):
            out[i] = m
        if on_done is not None:
            on_done(len(c))

    if workers == 1:
        for c in chunks:
            take(c, _run_chunk([scns[i] for i in c]))
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = {pool.submit(_run_chunk, [scns[i] for i in c]): c for c in chunks}
            for f in as_completed(futures):
                take(futures[f], f.result())
    for i, s in enumerate(scns):  # what the batch does not model
        if out[i] is None:
            out[i] = run_one(s)
            if on_done is not None:
                on_done(1)
    return out  # type: ignore[return-value]
