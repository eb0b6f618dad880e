"""The plant's part of a scenario: sample grid, grade, plant and sensors sections, Table 1.

Parsed from the merged scenario mapping (``epw_core.scenario_file``, whose packaged paper
file holds every default); ``build`` makes the plant and its drive supervisor.  Pure: no
middleware.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from epw_core import validate
from epw_core.scenario_file import SampleGrid, ScenarioError, ScenarioFile, parsing
from epw_core.signals import PiecewiseLinear
from epw_plant.drive import DriveParams, DriveSupervisor
from epw_plant.model import PlantModel
from epw_plant.params import EPWParams
from epw_plant.plant import Plant
from epw_plant.sensors import SensorParams

PLANT_KEYS = frozenset({"inertia_scale", "v_bus_limit", "substeps", "params", "params_file"})
SENSOR_KEYS = frozenset(f.name for f in dataclasses.fields(SensorParams))


def table1(scenario: ScenarioFile) -> EPWParams:
    """The plant's true Table 1: the paper's with the plant section's ``params_file`` and then
    ``params`` applied (the plant only; the controller side has ``nominal_table1``)."""
    pl = scenario.section("plant", PLANT_KEYS)
    with parsing():
        params = EPWParams()
        if pl.get("params_file"):
            params = EPWParams.from_yaml(scenario.path(pl["params_file"]))
        return params.replace(**(pl.get("params") or {}))


def nominal_table1(scenario: ScenarioFile) -> EPWParams:
    """The controller side's Table 1 (control law, reference generator): the paper's with
    ``controller.model`` applied; the plant's ``params`` (the truth) do not reach it. Read
    here, below both parts that use it; the controller's config checks the section's keys."""
    ctl = scenario.data.get("controller")
    model = ctl.get("model") if isinstance(ctl, dict) else None
    if model is None:
        return EPWParams()
    if not isinstance(model, dict):
        raise ScenarioError(f"scenario controller.model={model!r}: must be a mapping "
                            "name: value of Table 1 overrides")
    with parsing():
        return EPWParams().replace(**model)


def sensor_params(scenario: ScenarioFile) -> SensorParams:
    """The ``sensors`` section (ScenarioError naming key, value, rule)."""
    with parsing():
        return SensorParams(**scenario.section("sensors", SENSOR_KEYS))


@dataclass(frozen=True)
class PlantConfig(SampleGrid):
    """What the plant needs of a scenario. Times in s, grade as tan(ψ), voltage in V."""

    grade: PiecewiseLinear
    inertia_scale: float  # scales Je (a and b) in the plant only
    v_bus_limit: float | None  # inverter |v_dq| limit; None = off
    substeps: int  # RK4 sub-steps per ts
    params: EPWParams  # the truth (the controller's model is its own)
    sensors: SensorParams = SensorParams()  # the drive's sensors and delay (default: off)

    @classmethod
    def from_file(cls, scenario: ScenarioFile) -> PlantConfig:
        """The plant's sections of ``scenario`` (ScenarioError naming key, value, rule)."""
        ts, duration = scenario.grid()
        pl = scenario.section("plant", PLANT_KEYS)
        points = scenario.section("grade", {"points"}).get("points", [])
        with parsing():
            grade = PiecewiseLinear.from_points(points)
        v_lim: Any = pl.get("v_bus_limit")
        return cls(
            ts=ts,
            duration=duration,
            grade=grade,
            inertia_scale=validate.positive("scenario plant.inertia_scale",
                                            pl.get("inertia_scale"), error=ScenarioError),
            v_bus_limit=None if v_lim is None else validate.positive(
                "scenario plant.v_bus_limit", v_lim, error=ScenarioError),
            substeps=validate.integer("scenario plant.substeps", pl.get("substeps"), lo=1,
                                      error=ScenarioError),
            params=table1(scenario),
            sensors=sensor_params(scenario),
        )

    def build(self, drive: DriveParams | None = None) -> tuple[Plant, DriveSupervisor]:
        """The plant and its drive supervisor (``drive``: default ``DriveParams`` with this
        inverter limit)."""
        plant = Plant(PlantModel(self.params, self.inertia_scale, self.grade), self.ts,
                      self.substeps, self.v_bus_limit, sensors=self.sensors)
        dp = drive or DriveParams(v_limit=self.v_bus_limit)
        return plant, DriveSupervisor(dp, self.ts, self.params.R)
