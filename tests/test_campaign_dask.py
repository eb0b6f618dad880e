"""The Dask backend on a two-worker LocalCluster (worker processes: the runs are pickled to
them as to a remote cluster) gives the local backend's table exactly."""

from __future__ import annotations

import pytest

from epw_campaign import execute, parse_spec, runner
from epw_campaign.execute import select

pytest.importorskip("distributed")

SPEC = {
    "seed": 11, "runs": 3, "batch_size": 2,
    "fixed": {"duration": 0.3},
    "vary": {"plant.params.R_s": {"scale": {"uniform": [0.8, 1.2]}},
             "plant.inertia_scale": {"normal": [1.0, 0.1]},
             "controller.kind": {"grid": ["fsmc", "smc"]}},
    "bounds": {"max_abs_e_m": {"max": 5e-5}},
}


def test_dask_local_cluster_table_equals_local_backend():
    spec = parse_spec(SPEC, metrics=runner.metric_names())
    runs = select(spec)
    local = execute(spec, runs, workers=1)
    done: list[int] = []
    dask = execute(spec, runs, backend="dask", workers=2, on_done=done.append)
    assert dask.equals(local)
    assert sum(done) == len(runs) == 6 and len(done) == 3  # one progress step per chunk
    assert set(local["verdict"].to_pylist()) <= {"ok", "out_of_bounds"}


def test_dask_bad_scheduler_is_a_backend_error():
    import dask

    spec = parse_spec({**SPEC, "runs": 1}, metrics=runner.metric_names())
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}), \
            pytest.raises(runner.BackendError, match="--scheduler tcp://127.0.0.1:9: cannot"):
        execute(spec, select(spec), backend="dask", scheduler="tcp://127.0.0.1:9")
