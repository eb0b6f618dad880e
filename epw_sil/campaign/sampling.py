"""The runs of a spec: sampled values (numpy ``Generator``), each run's scenario mapping.

Same spec and seed -> the same values in the same order (``default_rng(seed)``; draw by
draw, each draw one value per random quantity in the spec's order, so the first N draws are
the same whatever ``runs`` is).  Run ``i`` is draw ``i // G``, grid point
``i % G`` (G the grid's size; the cartesian product in the spec's order, last quantity
fastest).  A run's scenario is ``spec.base`` with each value set at its path; its column in
the table is the quantity (``<path>.scale`` for a scale factor) holding the sampled value.
"""

from __future__ import annotations

import copy
import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np

from epw_msgs_py.errors import EpwError
from epw_msgs_py.scenario_file import ScenarioFile
from epw_plant.config import nominal_table1, table1
from epw_sil.campaign.spec import DERIVED, Dist, Spec, SpecError, get_path, set_path
from epw_sil.scenario import Scenario


@dataclass(frozen=True)
class Run:
    """One run: its index, its random draw, its sampled values by column, its scenario."""

    index: int
    draw: int
    values: dict[str, Any]
    scenario: dict[str, Any]


def column(quantity: str, dist: Dist) -> str:
    """The table column of a quantity."""
    return f"{quantity}.scale" if dist.scale else quantity


def _scaled_points(points: Any, where: str, peak: float) -> list[list[float]]:
    """``points`` [[t, y], ...] scaled so that the point of largest |y| becomes ``peak``."""
    try:
        ys = [float(y) for _, y in points]
    except (TypeError, ValueError) as exc:
        raise SpecError(f"vary {where}: the base profile {points!r} is not [[t, y], ...]") \
            from exc
    big = max(ys, key=abs, default=0.0)
    if big == 0.0:
        raise SpecError(f"vary {where}: the base profile {points!r} is 0 everywhere; "
                        "set a non-zero shape in fixed (e.g. grade: {points: [[4.5, 0], "
                        "[5.5, 1]]})")
    return [[t, peak if y == big else y * (peak / big)] for t, y in points]


def apply(data: dict[str, Any], quantity: str, dist: Dist, value: Any) -> None:
    """Set ``quantity`` to the sampled ``value`` in the scenario mapping ``data``."""
    if quantity in DERIVED:
        sec, key = DERIVED[quantity]
        base = get_path(data, f"{sec}.{key}")
        peak = value * _peak(base) if dist.scale else value
        set_path(data, f"{sec}.{key}", _scaled_points(base, quantity, peak))
        return
    if dist.scale:
        value = value * _base_value(data, quantity)
    set_path(data, quantity, value)


def _peak(points: Any) -> float:
    return max((float(y) for _, y in points), key=abs, default=0.0)


def _base_value(data: dict[str, Any], quantity: str) -> float:
    """What a scale factor multiplies: the scenario's value, or Table 1's for plant.params.*
    (the plant's truth) and controller.model.* (the controller's nominal model)."""
    try:
        base = get_path(data, quantity)
    except KeyError:
        parts = quantity.split(".")
        tables = {("plant", "params"): table1, ("controller", "model"): nominal_table1}
        if tuple(parts[:2]) in tables and len(parts) == 3:
            try:
                base = getattr(tables[tuple(parts[:2])](ScenarioFile(data)), parts[2])
            except (AttributeError, EpwError):
                raise SpecError(f"vary {quantity}: no Table 1 parameter {parts[2]!r}") from None
        else:
            raise SpecError(f"vary {quantity}: scale needs a base value, and the scenario has "
                            "none; set it in fixed or vary the value itself") from None
    if isinstance(base, bool) or not isinstance(base, (int, float)):
        raise SpecError(f"vary {quantity}: scale needs a numeric base value, got {base!r}")
    return float(base)


def _py(value: Any) -> Any:
    """A numpy scalar as the Python value YAML and the validators expect."""
    if isinstance(value, np.generic):
        return value.item()
    return value


def build(data: dict[str, Any], where: str) -> Scenario:
    """The cores' ``Scenario`` of a run's mapping (SpecError naming the run on bad values)."""
    try:
        return Scenario.from_file(ScenarioFile(copy.deepcopy(data)))
    except EpwError as exc:
        raise SpecError(f"{where}: {exc}") from exc


def check_quantities(spec: Spec) -> None:
    """Each quantity at each grid value, or at one representative value, so that a bad path
    or grid value fails before sampling (a random value out of range fails when its run's
    scenario is built, naming the run)."""
    for q, d in spec.vary.items():
        for v in d.values if d.kind == "grid" else (1.0 if d.scale else d.first(),):
            data = copy.deepcopy(spec.base)
            apply(data, q, d, v)
            build(data, f"vary {q}={v!r}")


def sample(spec: Spec) -> list[Run]:
    """Every run of ``spec``, in index order."""
    rng = np.random.default_rng(spec.seed)
    draws: dict[str, list[float]] = {q: [] for q in spec.random}
    for _ in range(spec.runs):  # draw by draw: the first N draws do not depend on ``runs``
        for q, d in spec.random.items():
            draws[q].append(float(rng.uniform(d.a, d.b) if d.kind == "uniform"
                                  else rng.normal(d.a, d.b)))
    grid = spec.grid
    points = list(itertools.product(*(d.values for d in grid.values())))
    runs: list[Run] = []
    for draw in range(spec.runs):
        for point in points:
            chosen = {q: draws[q][draw] for q in draws}
            chosen.update(zip(grid, point))
            data = copy.deepcopy(spec.base)
            values: dict[str, Any] = {}
            for q, d in spec.vary.items():  # the spec's order: derived keys after their base
                v = _py(chosen[q])
                apply(data, q, d, v)
                values[column(q, d)] = v
            runs.append(Run(len(runs), draw, values, data))
    return runs
