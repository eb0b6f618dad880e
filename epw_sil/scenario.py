"""A scenario (trajectory, steering, grade, plant and controller settings) from one YAML file.

The paper's section-4 scenario is the packaged default, ``paper_scenario.yaml``. A user file
is merged over it key by key; an unknown key, a bad value or a missing file raises
``ScenarioError`` naming the key, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from epw_controller.smc import ControllerParams
from epw_msgs_py.errors import EpwError
from epw_plant.drive import DEFAULT_V_LIMIT
from epw_plant.integrator import DEFAULT_SUBSTEPS
from epw_plant.params import EPWParams
from epw_plant.signals import PiecewiseLinear
from epw_trajectory.quintic import CentreProfile
from epw_trajectory.steering import SteeringParams

PAPER_SCENARIO = "paper_scenario.yaml"


class ScenarioError(EpwError):
    """A scenario file that cannot be used as written."""


@dataclass(frozen=True)
class Scenario:
    """Everything one run needs. Times in s, angles in rad, grade as tan(ψ)."""

    ts: float = 0.001
    duration: float = 11.5
    trajectory: CentreProfile = field(default_factory=CentreProfile)
    steering: PiecewiseLinear = field(default_factory=PiecewiseLinear)
    steering_shaper: SteeringParams = field(default_factory=SteeringParams)
    grade: PiecewiseLinear = field(default_factory=PiecewiseLinear)
    inertia_scale: float = 1.0
    v_bus_limit: float | None = DEFAULT_V_LIMIT  # V; None = off
    substeps: int = DEFAULT_SUBSTEPS
    params: EPWParams = field(default_factory=EPWParams)
    controller: ControllerParams = field(default_factory=ControllerParams)

    @property
    def ts_ns(self) -> int:
        """Sample period in integer nanoseconds (stamps are k * ts_ns)."""
        return round(self.ts * 1e9)

    @property
    def n_steps(self) -> int:
        """Number of sample periods simulated."""
        return round(self.duration / self.ts)

    def with_overrides(
        self,
        *,
        controller: str | None = None,
        inertia_scale: float | None = None,
        ts: float | None = None,
    ) -> Scenario:
        """The command-line overrides, validated like the file."""
        data: dict[str, Any] = {}
        if controller is not None:
            data["controller"] = {"kind": controller}
        if inertia_scale is not None:
            data["plant"] = {"inertia_scale": inertia_scale}
        if ts is not None:
            data["ts"] = ts
        return _build(_merge(self._source, data)) if data else self

    _source: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)


_TOP = {"ts", "duration", "trajectory", "steering", "grade", "plant", "controller"}
_SECTIONS = {
    "trajectory": {"distance", "duration", "cruise_speed"},
    "steering": {"points_deg", "points", "rate_max", "delta_max", "omega_n"},
    "grade": {"points"},
    "plant": {"inertia_scale", "v_bus_limit", "substeps", "params", "params_file"},
    "controller": {f.name for f in dataclasses.fields(ControllerParams)},
}


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, val in over.items():
        if isinstance(val, dict) and isinstance(out.get(key), dict) and key != "params":
            out[key] = _merge(out[key], val)
        else:
            out[key] = val
    return out


def _check_keys(where: str, data: Any, allowed: set[str]) -> dict[str, Any]:
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ScenarioError(f"scenario {where}: must be a mapping, got {data!r}")
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ScenarioError(
            f"scenario {where}: unknown key {unknown[0]!r}; allowed: {', '.join(sorted(allowed))}"
        )
    return data


def _positive(where: str, val: Any) -> float:
    if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
        raise ScenarioError(f"scenario {where}={val!r}: must be a finite number > 0")
    if not val > 0:
        raise ScenarioError(f"scenario {where}={val!r}: must be > 0")
    return float(val)


def _build(data: dict[str, Any], base_dir: Path | None = None) -> Scenario:
    data = _check_keys("top level", data, _TOP)
    sec = {name: _check_keys(name, data.get(name), keys) for name, keys in _SECTIONS.items()}
    try:
        ts = _positive("ts", data.get("ts", 0.001))
        traj = CentreProfile(**sec["trajectory"])
        duration = _positive("duration", data.get("duration", traj.duration))
        if duration < ts:
            raise ScenarioError(f"scenario duration={duration} s: must be >= ts={ts} s")
        st = dict(sec["steering"])
        if "points_deg" in st and "points" in st:
            raise ScenarioError("scenario steering: give points_deg or points (rad), not both")
        if "points_deg" in st:
            steering = PiecewiseLinear.from_points(st.pop("points_deg"), math.pi / 180.0)
        else:
            steering = PiecewiseLinear.from_points(st.pop("points", []))
        shaper = SteeringParams(**st)
        grade = PiecewiseLinear.from_points(sec["grade"].get("points", []))
        pl = sec["plant"]
        params = EPWParams()
        if pl.get("params_file"):
            pf = Path(pl["params_file"])
            if not pf.is_absolute() and base_dir is not None:
                pf = base_dir / pf
            params = EPWParams.from_yaml(pf)
        params = params.replace(**(pl.get("params") or {}))
        v_lim = pl.get("v_bus_limit")
        substeps = pl.get("substeps", DEFAULT_SUBSTEPS)
        if not isinstance(substeps, int) or isinstance(substeps, bool) or substeps < 1:
            raise ScenarioError(f"scenario plant.substeps={substeps!r}: must be an integer >= 1")
        return Scenario(
            ts=ts,
            duration=duration,
            trajectory=traj,
            steering=steering,
            steering_shaper=shaper,
            grade=grade,
            inertia_scale=_positive("plant.inertia_scale", pl.get("inertia_scale", 1.0)),
            v_bus_limit=None if v_lim is None else _positive("plant.v_bus_limit", v_lim),
            substeps=substeps,
            params=params,
            controller=ControllerParams(**sec["controller"]),
            _source=data,
        )
    except ScenarioError:
        raise
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"scenario: {exc}") from exc


def paper_scenario_data() -> dict[str, Any]:
    """The packaged paper scenario as a mapping."""
    text = resources.files("epw_sil").joinpath(PAPER_SCENARIO).read_text()
    return yaml.safe_load(text)


def load_scenario(path: str | Path | None = None) -> Scenario:
    """The paper scenario, with the file at ``path`` (if any) merged over it."""
    base = paper_scenario_data()
    if path is None:
        return _build(base)
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ScenarioError(f"scenario file {path}: cannot read ({exc.strerror})") from exc
    try:
        user = yaml.safe_load(text) or {}
    except yaml.YAMLError as exc:
        raise ScenarioError(f"scenario file {path}: not valid YAML ({exc})") from exc
    if not isinstance(user, dict):
        raise ScenarioError(f"scenario file {path}: must hold a mapping")
    _check_keys(f"file {path}", user, _TOP)
    return _build(_merge(base, user), path.parent)
