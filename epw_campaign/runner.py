"""Running a campaign's scenarios: fixed chunks through the batched core, on a backend.

The runs are cut into chunks of ``batch_size`` in index order, the same cut whatever the
backend or the number of workers, and each chunk goes through ``run_batch`` in one process:
so the local and the Dask backends compute every run with the same operations and give the
identical table.  ``local`` maps the chunks over a process pool (``workers``; 1 = in this
process); ``dask`` submits them to a ``distributed`` cluster (a ``LocalCluster`` of
``workers`` processes unless ``scheduler`` names one; its workers need this project
importable).  ``on_done(n)`` is called as chunks finish (the progress bar).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import fields
from typing import Any

from epw_core.errors import EpwError
from epw_sim.batch import RunMetrics, run_batch
from epw_sim.scenario import Scenario

BACKENDS = ("local", "dask")
Chunk = list[tuple[int, Scenario]]
Result = tuple[int, dict[str, Any]]


class BackendError(EpwError):
    """A backend that cannot be used (bad scheduler address, dask missing)."""


def metric_names() -> tuple[str, ...]:
    """The scalar fields of ``RunMetrics`` (what bounds and the report may name)."""
    return tuple(f.name for f in fields(RunMetrics) if "tuple" not in str(f.type))


def chunks(scns: Sequence[tuple[int, Scenario]], size: int) -> list[Chunk]:
    """``scns`` cut into consecutive chunks of ``size``."""
    return [list(scns[i:i + size]) for i in range(0, len(scns), size)]


def run_chunk(chunk: Chunk) -> list[Result]:
    """One chunk through the batched core in this process: (run index, metrics) each."""
    metrics = run_batch([s for _, s in chunk], workers=1)
    return [(i, m.as_dict()) for (i, _), m in zip(chunk, metrics)]


def _default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
               else os.cpu_count() or 1)


def run_local(parts: list[Chunk], workers: int | None,
              on_done: Callable[[int], None]) -> list[Result]:
    """The chunks over a process pool (``workers`` processes; 1: here, in order)."""
    n = min(workers or _default_workers(), len(parts))
    out: list[Result] = []
    if n <= 1:
        for part in parts:
            out.extend(run_chunk(part))
            on_done(len(part))
        return out
    with ProcessPoolExecutor(max_workers=n) as pool:
        futs = {pool.submit(run_chunk, part): len(part) for part in parts}
        for fut in as_completed(futs):
            out.extend(fut.result())
            on_done(futs[fut])
    return out


def run_dask(parts: list[Chunk], workers: int | None, scheduler: str | None,
             on_done: Callable[[int], None], processes: bool = True) -> list[Result]:
    """The chunks on a Dask cluster: ``scheduler`` (``tcp://HOST:PORT``) or a LocalCluster of
    ``workers`` single-threaded workers (processes, or threads if ``processes`` is False)."""
    try:
        from distributed import Client, LocalCluster
        from distributed import as_completed as dask_completed
    except ImportError as exc:
        raise BackendError("--backend dask: needs the 'distributed' package "
                           "(pip install distributed)") from exc
    cluster = None
    try:
        if scheduler is None:
            cluster = LocalCluster(n_workers=workers or _default_workers(),
                                   threads_per_worker=1, processes=processes,
                                   dashboard_address=None, silence_logs=40)
            client = Client(cluster)
        else:
            client = Client(scheduler)  # waits distributed.comm.timeouts.connect (30 s)
    except (OSError, TimeoutError, ValueError) as exc:
        if cluster is not None:
            cluster.close()
        raise BackendError(f"--scheduler {scheduler}: cannot connect ({exc})") from exc
    try:
        futs = [client.submit(run_chunk, part, pure=False) for part in parts]
        sizes = {f.key: len(p) for f, p in zip(futs, parts)}
        out: list[Result] = []
        for fut in dask_completed(futs):
            out.extend(fut.result())
            on_done(sizes[fut.key])
        return out
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_all(scns: Sequence[tuple[int, Scenario]], *, batch_size: int, backend: str = "local",
            workers: int | None = None, scheduler: str | None = None,
            on_done: Callable[[int], None] = lambda n: None,
            processes: bool = True) -> dict[int, dict[str, Any]]:
    """Metrics of every (index, scenario), by index."""
    if backend not in BACKENDS:
        raise BackendError(f"--backend {backend!r}: must be one of {', '.join(BACKENDS)}")
    parts = chunks(scns, batch_size)
    if backend == "local":
        res = run_local(parts, workers, on_done)
    else:
        res = run_dask(parts, workers, scheduler, on_done, processes)
    return dict(res)


# --- verdicts -------------------------------------------------------------------------------
def unstable(metrics: dict[str, Any]) -> bool:
    """The run diverged: its drive stopped (safe state) or a figure is not finite."""
    for key in ("stable", "drive_running"):
        if key in metrics and not metrics[key]:
            return True
    if metrics.get("fault"):
        return True
    return any(isinstance(v, float) and not math.isfinite(v) for v in metrics.values())
