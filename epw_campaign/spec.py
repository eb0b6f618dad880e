"""A campaign spec: which scenario quantities vary, how, how many runs, and the bounds.

A spec is YAML (``campaigns/*.yaml``)::

    name: envelope            # optional (default: the file's stem)
    seed: 1                   # numpy Generator seed (default 0)
    runs: 200                 # random draws (default 1); grids multiply them
    scenario: base.yaml       # optional scenario file (relative to the spec) over the paper's
    controller: fsmc          # optional shorthand for fixed controller.kind
    fixed: {duration: 11.5}   # scenario overrides for every run (nested as in a scenario file)
    vary:                     # quantity -> distribution
      plant.params.M: {scale: {uniform: [0.8, 1.2]}}
      grade.peak: {uniform: [0.0, 0.15]}
      controller.kind: {grid: [fsmc, smc]}
    bounds:                   # metric -> {max: x} and/or {min: x}; a run outside is out_of_bounds
      max_abs_e_m: {max: 0.001}
    report: {error: max_abs_e_m, voltage: peak_abs_v, chattering: tv_vq}
    batch_size: 50            # runs per task (fixed, so every backend batches alike)

A *quantity* is a dotted path into the scenario mapping (``ts``, ``plant.params.R_s``,
``plant.inertia_scale``, ``controller.k_right``, ``sensors.<key>`` once that section exists...):
the value is set there, merged over the paper scenario, and parsed by the cores as any scenario
file is, so a new scenario key can be varied without code here.  Two derived quantities
(the only ones): ``grade.peak`` and ``steering.peak_deg`` scale the base profile's points so
that its point of largest magnitude equals the sample (the paper's grade ramp 0 -> 10 %,
the paper's steering 0 -> -0.1 deg).

Distributions: ``{uniform: [lo, hi]}``, ``{normal: [mean, std]}``, ``{grid: [v, ...]}`` or
``{grid: {start: a, stop: b, num: n}}`` (inclusive linspace).  ``{scale: DIST}`` samples a
factor applied to the base value (the fixed / scenario value, or Table 1 for
``plant.params.*`` and ``controller.model.*``).  Random draws come from
``numpy.random.default_rng(seed)``, draw by draw and within a draw quantity by quantity
in the spec's order (so the first N draws of a spec do not depend on ``runs``); every grid
point is run with every draw (so grid values, e.g. two controllers, are compared over the
same draws).  Every error is a ``SpecError`` naming
the field, the value and what is allowed.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from epw_campaign.quantity import DERIVED, Dist, SpecError, check_quantities, set_path
from epw_core import validate
from epw_core.errors import EpwError
from epw_core.scenario_file import TOP_LEVEL, load_file

SPEC_KEYS = ("name", "description", "seed", "runs", "scenario", "controller", "fixed", "vary",
             "bounds", "report", "batch_size")
DIST_KINDS = ("uniform", "normal", "grid")
REPORT_KEYS = {"error": "max_abs_e_m", "voltage": "peak_abs_v", "chattering": "tv_vq"}
MAX_RUNS = 1_000_000


@dataclass(frozen=True)
class Bound:
    """A metric's allowed interval (None = open end)."""

    metric: str
    lo: float | None = None
    hi: float | None = None

    def holds(self, value: float | None) -> bool:
        """Within the bound (None, a time that did not happen, is within any)."""
        if value is None:
            return True
        return (self.lo is None or value >= self.lo) and (self.hi is None or value <= self.hi)

    def text(self) -> str:
        parts = ([f"{self.metric} >= {self.lo:g}"] if self.lo is not None else []) + \
                ([f"{self.metric} <= {self.hi:g}"] if self.hi is not None else [])
        return " and ".join(parts)


@dataclass(frozen=True)
class Spec:
    """A validated campaign spec; ``base`` is the scenario mapping every run starts from (the
    paper's, the spec's ``scenario`` file and ``fixed`` merged)."""

    name: str
    seed: int
    runs: int
    vary: dict[str, Dist]
    bounds: tuple[Bound, ...]
    base: dict[str, Any] = field(repr=False)
    report: dict[str, str]
    batch_size: int = 50
    description: str = ""
    source: dict[str, Any] = field(default_factory=dict, repr=False)  # scenario, controller, fixed

    @property
    def grid(self) -> dict[str, Dist]:
        return {q: d for q, d in self.vary.items() if d.kind == "grid"}

    @property
    def random(self) -> dict[str, Dist]:
        return {q: d for q, d in self.vary.items() if d.kind != "grid"}

    @property
    def n_runs(self) -> int:
        n = self.runs
        for d in self.grid.values():
            n *= len(d.values)
        return n

    def resolved(self) -> dict[str, Any]:
        """The spec with every default filled in (``DIR/spec.yaml``): the same runs again."""
        out: dict[str, Any] = {"name": self.name}
        if self.description:
            out["description"] = self.description
        out.update(seed=self.seed, runs=self.runs, batch_size=self.batch_size)
        out.update({k: v for k, v in self.source.items() if v is not None})
        out["vary"] = {q: d.as_yaml() for q, d in self.vary.items()}
        out["bounds"] = {b.metric: {k: v for k, v in (("min", b.lo), ("max", b.hi))
                                    if v is not None} for b in self.bounds}
        out["report"] = dict(self.report)
        return out


# --- mapping helpers -------------------------------------------------------------------------
def deep_merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` into a copy of ``base``, every nested mapping merged (``params`` too: a spec's
    fixed Table 1 overrides add to a scenario file's)."""
    out = copy.deepcopy(base)
    for key, val in over.items():
        if isinstance(val, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], val)
        else:
            out[key] = copy.deepcopy(val)
    return out


# --- parsing ---------------------------------------------------------------------------------
def _number(where: str, value: Any, **kw: Any) -> float:
    return validate.number(where, value, error=SpecError, **kw)


def _pair(where: str, value: Any) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise SpecError(f"{where}={value!r}: must be a list of two numbers [a, b]")
    return _number(f"{where}[0]", value[0]), _number(f"{where}[1]", value[1])


def _grid_values(where: str, value: Any) -> tuple[Any, ...]:
    if isinstance(value, dict):
        extra = sorted(set(value) - {"start", "stop", "num"})
        if extra or len(value) != 3:
            raise SpecError(f"{where}={value!r}: must be a list of values or "
                            "{start: a, stop: b, num: n}")
        a = _number(f"{where}.start", value["start"])
        b = _number(f"{where}.stop", value["stop"])
        n = validate.integer(f"{where}.num", value["num"], lo=1, hi=MAX_RUNS, error=SpecError)
        # 12 significant digits: 0.0025, not the 0.0025000000000000005 of the arithmetic
        return tuple(float(f"{a + (b - a) * i / (n - 1) if n > 1 else a:.12g}") for i in range(n))
    if not isinstance(value, list) or not value:
        raise SpecError(f"{where}={value!r}: must be a non-empty list of values or "
                        "{start: a, stop: b, num: n}")
    kinds = set()
    for i, v in enumerate(value):
        if validate.is_integer(v):
            kinds.add("int")
        elif validate.is_number(v):
            kinds.add("float")
        elif isinstance(v, str):
            kinds.add("str")
        else:
            raise SpecError(f"{where}[{i}]={v!r}: must be a finite number or a string")
    if "str" in kinds and len(kinds) > 1:
        raise SpecError(f"{where}={value!r}: must be all numbers or all strings")
    if len(set(value)) != len(value):
        raise SpecError(f"{where}={value!r}: values must be distinct")
    if kinds == {"int", "float"}:
        return tuple(float(v) for v in value)
    return tuple(value)


def parse_dist(where: str, value: Any, scale: bool = False) -> Dist:
    """A distribution mapping (see the module docstring)."""
    allowed = (*DIST_KINDS, *(() if scale else ("scale",)))
    if not isinstance(value, dict) or len(value) != 1 or next(iter(value)) not in allowed:
        raise SpecError(f"{where}={value!r}: must be one of "
                        + ", ".join(f"{{{k}: ...}}" for k in allowed))
    kind, arg = next(iter(value.items()))
    w = f"{where}.{kind}"
    if kind == "scale":
        return parse_dist(w, arg, scale=True)
    if kind == "grid":
        vals = _grid_values(w, arg)
        if scale and not all(validate.is_number(v) for v in vals):
            raise SpecError(f"{w}={arg!r}: a scale factor must be a number")
        return Dist("grid", values=vals, scale=scale)
    a, b = _pair(w, arg)
    if kind == "uniform" and not b > a:
        raise SpecError(f"{w}={arg!r}: must be [lo, hi] with hi > lo")
    if kind == "normal" and not b > 0:
        raise SpecError(f"{w}={arg!r}: must be [mean, std] with std > 0")
    return Dist(kind, a, b, scale=scale)


def _quantity(q: Any) -> str:
    if not isinstance(q, str) or not all(q.split(".")):
        raise SpecError(f"vary key {q!r}: must be a dotted scenario path such as plant.params.M")
    top = q.split(".")[0]
    if top not in TOP_LEVEL:
        raise SpecError(f"vary {q!r}: unknown scenario key {top!r}; allowed: "
                        + ", ".join(sorted(TOP_LEVEL)) + " (or " + ", ".join(DERIVED) + ")")
    return q


def _bounds(value: Any, metrics: tuple[str, ...]) -> tuple[Bound, ...]:
    if value is None:
        return ()
    if not isinstance(value, dict):
        raise SpecError(f"bounds={value!r}: must be a mapping metric -> {{max: x}} / {{min: x}}")
    out = []
    for metric, lim in value.items():
        if metric not in metrics:
            raise SpecError(f"bounds {metric!r}: unknown metric; allowed: {', '.join(metrics)}")
        if not isinstance(lim, dict) or not lim or set(lim) - {"min", "max"}:
            raise SpecError(f"bounds {metric}={lim!r}: must be {{max: x}}, {{min: x}} or both")
        lo = None if "min" not in lim else _number(f"bounds {metric}.min", lim["min"])
        hi = None if "max" not in lim else _number(f"bounds {metric}.max", lim["max"])
        if lo is not None and hi is not None and lo > hi:
            raise SpecError(f"bounds {metric}={lim!r}: min must be <= max")
        out.append(Bound(metric, lo, hi))
    return tuple(out)


def parse_spec(data: Any, *, metrics: tuple[str, ...], base_dir: Path | None = None,
               default_name: str = "campaign") -> Spec:
    """A validated ``Spec`` from the YAML mapping ``data``; ``metrics`` are the names a bound
    or the report may use (``RunMetrics`` fields)."""
    if not isinstance(data, dict):
        raise SpecError(f"spec: must be a mapping, got {data!r}")
    unknown = sorted(set(data) - set(SPEC_KEYS))
    if unknown:
        raise SpecError(f"spec: unknown key {unknown[0]!r}; allowed: {', '.join(SPEC_KEYS)}")
    name = data.get("name", default_name)
    if not isinstance(name, str) or not name:
        raise SpecError(f"spec name={name!r}: must be a non-empty string")
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise SpecError(f"spec description={desc!r}: must be a string")
    seed = validate.integer("spec seed", data.get("seed", 0), lo=0, error=SpecError)
    runs = validate.integer("spec runs", data.get("runs", 1), lo=1, hi=MAX_RUNS, error=SpecError)
    batch = validate.integer("spec batch_size", data.get("batch_size", 50), lo=1, hi=10_000,
                             error=SpecError)
    vary_in = data.get("vary") or {}
    if not isinstance(vary_in, dict):
        raise SpecError(f"spec vary={vary_in!r}: must be a mapping quantity -> distribution")
    vary = {_quantity(q): parse_dist(f"vary {q}", d) for q, d in vary_in.items()}
    if not any(d.kind != "grid" for d in vary.values()) and runs != 1:
        raise SpecError(f"spec runs={runs}: must be 1 when nothing is random (only grids)")
    report = dict(REPORT_KEYS)
    rep_in = data.get("report") or {}
    if not isinstance(rep_in, dict):
        raise SpecError(f"spec report={rep_in!r}: must be a mapping such as {REPORT_KEYS}")
    for key, metric in rep_in.items():
        if key not in REPORT_KEYS:
            raise SpecError(f"spec report {key!r}: unknown; allowed: {', '.join(REPORT_KEYS)}")
        report[key] = metric
    for key, metric in report.items():
        if metric not in metrics:
            raise SpecError(f"spec report {key}={metric!r}: unknown metric; allowed: "
                            + ", ".join(metrics))
    base, source = _base(data, base_dir)
    spec = Spec(name=name, seed=seed, runs=runs, vary=vary, bounds=_bounds(data.get("bounds"),
                metrics), base=base, report=report, batch_size=batch, description=desc,
                source=source)
    check_quantities(spec.vary, spec.base)  # the cores parse each path once
    return spec


def _base(data: dict[str, Any], base_dir: Path | None) -> tuple[dict[str, Any], dict[str, Any]]:
    """The scenario every run starts from, and the spec keys it came from."""
    scen = data.get("scenario")
    if scen is not None and not isinstance(scen, str):
        raise SpecError(f"spec scenario={scen!r}: must be a scenario file path")
    path = None
    if scen is not None:
        path = Path(scen)
        if not path.is_absolute() and base_dir is not None:
            path = (base_dir / path).resolve()
    try:
        sf = load_file(path)
    except EpwError as exc:
        raise SpecError(f"spec scenario: {exc}") from exc
    base = copy.deepcopy(sf.data)
    pf = (base.get("plant") or {}).get("params_file")
    if pf:  # absolute, so a row's scenario file works from any folder
        base["plant"]["params_file"] = str(sf.path(pf).resolve())
    fixed = data.get("fixed") or {}
    if not isinstance(fixed, dict):
        raise SpecError(f"spec fixed={fixed!r}: must be a mapping of scenario overrides")
    bad = sorted(set(fixed) - TOP_LEVEL)
    if bad:
        raise SpecError(f"spec fixed {bad[0]!r}: unknown scenario key; allowed: "
                        + ", ".join(sorted(TOP_LEVEL)))
    base = deep_merge(base, fixed)
    ctl = data.get("controller")
    if ctl is not None:
        validate.choice("spec controller", ctl, ("fsmc", "smc"), error=SpecError)
        if "kind" in (fixed.get("controller") or {}):
            raise SpecError("spec controller: given twice (also fixed controller.kind); keep one")
        set_path(base, "controller.kind", ctl)
    source = {"scenario": None if path is None else str(path), "controller": ctl,
              "fixed": fixed or None}
    return base, source


def load_spec(path: str | Path, *, metrics: tuple[str, ...], seed: int | None = None,
              runs: int | None = None) -> Spec:
    """The spec file at ``path`` (``seed`` / ``runs``: command-line overrides)."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise SpecError(f"spec {path}: cannot read ({exc.strerror})") from exc
    except yaml.YAMLError as exc:
        raise SpecError(f"spec {path}: not valid YAML ({' '.join(str(exc).split())})") from exc
    if isinstance(data, dict):
        if seed is not None:
            data["seed"] = seed
        if runs is not None:
            data["runs"] = runs
    return parse_spec(data, metrics=metrics, base_dir=path.parent, default_name=path.stem)
