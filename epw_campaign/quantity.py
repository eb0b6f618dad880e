"""A varied quantity: its distribution (:class:`Dist`), the dotted paths into a scenario
mapping, how a sampled value is set there (:func:`apply`: derived peaks, scale factors over
the scenario's or Table 1's value) and the cores' scenario built from it (:func:`build`).
:mod:`.spec` parses distributions into these, :mod:`.sampling` draws the values.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import numpy as np

from epw_core.errors import EpwError
from epw_core.scenario_file import ScenarioFile
from epw_plant.config import nominal_table1, table1
from epw_sim.scenario import Scenario

DERIVED = {"grade.peak": ("grade", "points"), "steering.peak_deg": ("steering", "points_deg")}


class SpecError(EpwError):
    """A campaign spec that cannot be used as written (names field, value, what is allowed)."""


@dataclass(frozen=True)
class Dist:
    """One quantity's distribution: ``kind`` uniform (a, b = lo, hi), normal (a, b = mean,
    std) or grid (``values``); ``scale``: the sample multiplies the base value."""

    kind: str
    a: float = 0.0
    b: float = 0.0
    values: tuple[Any, ...] = ()
    scale: bool = False

    def first(self) -> Any:
        """A representative value (to check the quantity's path before sampling)."""
        return self.values[0] if self.kind == "grid" else self.a

    def as_yaml(self) -> dict[str, Any]:
        d: dict[str, Any] = ({"grid": list(self.values)} if self.kind == "grid"
                             else {self.kind: [self.a, self.b]})
        return {"scale": d} if self.scale else d


def get_path(data: dict[str, Any], path: str) -> Any:
    """The value at dotted ``path`` (KeyError if absent)."""
    val: Any = data
    for key in path.split("."):
        if not isinstance(val, dict) or key not in val:
            raise KeyError(path)
        val = val[key]
    return val


def set_path(data: dict[str, Any], path: str, value: Any) -> None:
    """Set dotted ``path`` in ``data``, creating mappings on the way."""
    keys = path.split(".")
    node = data
    for key in keys[:-1]:
        if not isinstance(node.get(key), dict):
            node[key] = {}
        node = node[key]
    node[keys[-1]] = value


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
        table = tables.get((parts[0], parts[1])) if len(parts) == 3 else None
        if table is not None:
            try:
                base = getattr(table(ScenarioFile(data)), parts[2])
            except (AttributeError, EpwError):
                raise SpecError(f"vary {quantity}: no Table 1 parameter {parts[2]!r}") from None
        else:
            raise SpecError(f"vary {quantity}: scale needs a base value, and the scenario has "
                            "none; set it in fixed or vary the value itself") from None
    if isinstance(base, bool) or not isinstance(base, (int, float)):
        raise SpecError(f"vary {quantity}: scale needs a numeric base value, got {base!r}")
    return float(base)


def python_value(value: Any) -> Any:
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


def check_quantities(vary: dict[str, Dist], base: dict[str, Any]) -> None:
    """Each quantity at each grid value, or at one representative value, so that a bad path
    or grid value fails before sampling (a random value out of range fails when its run's
    scenario is built, naming the run)."""
    for q, d in vary.items():
        for v in d.values if d.kind == "grid" else (1.0 if d.scale else d.first(),):
            data = copy.deepcopy(base)
            apply(data, q, d, v)
            build(data, f"vary {q}={v!r}")
