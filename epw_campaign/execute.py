"""A campaign from spec to table: sample, build every scenario, run, tabulate."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pyarrow as pa
import yaml

from epw_campaign import quantity, runner, sampling, table
from epw_campaign.spec import Spec, SpecError


def select(spec: Spec, only: int | None = None) -> list[sampling.Run]:
    """The spec's runs (``only``: that one run, as sampled in the whole campaign)."""
    runs = sampling.sample(spec)
    if only is None:
        return runs
    if not 0 <= only < len(runs):
        raise SpecError(f"--only {only}: must be a run index in [0, {len(runs) - 1}]")
    return [runs[only]]


def execute(spec: Spec, runs: list[sampling.Run], *, backend: str = "local",
            workers: int | None = None, scheduler: str | None = None,
            on_done: Callable[[int], None] = lambda n: None,
            processes: bool = True) -> pa.Table:
    """The table of ``runs`` (from ``select``): every scenario is built (validated) first,
    then run on ``backend``."""
    scns = [(r.index, quantity.build(r.scenario, f"run {r.index} {r.values}")) for r in runs]
    metrics = runner.run_all(scns, batch_size=spec.batch_size, backend=backend,
                             workers=workers, scheduler=scheduler, on_done=on_done,
                             processes=processes)
    return table.build_table(runs, metrics, spec.bounds)


def scenario_yaml(run: sampling.Run, spec: Spec) -> str:
    """A run's whole scenario as a file ``scripts/simulate.py --scenario`` takes."""
    head = (f"# campaign {spec.name}, run {run.index} (seed {spec.seed}): "
            + ", ".join(f"{k}={v}" for k, v in run.values.items()) + "\n")
    data: dict[str, Any] = run.scenario
    return head + yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
