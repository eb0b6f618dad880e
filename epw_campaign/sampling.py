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

from epw_campaign.quantity import Dist, apply, python_value
from epw_campaign.spec import Spec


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
                v = python_value(chosen[q])
                apply(data, q, d, v)
                values[column(q, d)] = v
            runs.append(Run(len(runs), draw, values, data))
    return runs
