"""A scenario (trajectory, steering, grade, plant and controller settings) from one YAML file.

The file is read and merged over the paper's (``epw_core.scenario_file``); each part parses
its own sections (``PlantConfig``, ``TrajectoryConfig``, ``ControllerConfig``).  A
``Scenario`` is their union with one value per field (``ts`` is shared by all three; ``params``
is the plant's true Table 1, ``model`` the nominal one of the controller and the reference
generator), so a changed field (``dataclasses.replace``) reaches every part built from it.  An
unknown key, a bad value or a missing file raises ``ScenarioError`` naming the key, the value
and what is allowed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from epw_controller.config import ControllerConfig
from epw_controller.smc import ControllerParams
from epw_core.scenario_file import SampleGrid, ScenarioFile, load_file
from epw_core.signals import PiecewiseLinear
from epw_plant.config import PlantConfig
from epw_plant.params import EPWParams
from epw_plant.sensors import SensorParams
from epw_trajectory.config import TrajectoryConfig
from epw_trajectory.quintic import CentreProfile
from epw_trajectory.steering import SteeringParams


@dataclass(frozen=True)
class Scenario(SampleGrid):
    """Everything one run needs. Times in s, angles in rad, grade as tan(ψ)."""

    trajectory: CentreProfile
    steering: PiecewiseLinear
    steering_shaper: SteeringParams
    grade: PiecewiseLinear
    inertia_scale: float
    v_bus_limit: float | None  # V; None = off
    substeps: int
    params: EPWParams  # the plant's truth (plant.params)
    sensors: SensorParams  # the drive's sensors and delay (in the plant)
    model: EPWParams  # the controller side's nominal Table 1 (controller.model)
    controller: ControllerParams
    _source: ScenarioFile = field(repr=False, compare=False)

    @classmethod
    def from_file(cls, scenario: ScenarioFile) -> Scenario:
        """Every part's sections of ``scenario``."""
        pl = PlantConfig.from_file(scenario)
        tr = TrajectoryConfig.from_file(scenario)
        ctl = ControllerConfig.from_file(scenario)
        return cls(
            ts=pl.ts, duration=pl.duration, trajectory=tr.trajectory, steering=tr.steering,
            steering_shaper=tr.steering_shaper, grade=pl.grade, inertia_scale=pl.inertia_scale,
            v_bus_limit=pl.v_bus_limit, substeps=pl.substeps, params=pl.params,
            sensors=pl.sensors, model=ctl.params, controller=ctl.controller, _source=scenario,
        )

    @property
    def plant_config(self) -> PlantConfig:
        """The plant's part."""
        return PlantConfig(self.ts, self.duration, self.grade, self.inertia_scale,
                           self.v_bus_limit, self.substeps, self.params, self.sensors)

    @property
    def trajectory_config(self) -> TrajectoryConfig:
        """The reference generator's part."""
        return TrajectoryConfig(self.ts, self.duration, self.trajectory, self.steering,
                                self.steering_shaper, self.model)

    @property
    def controller_config(self) -> ControllerConfig:
        """The controller's part."""
        return ControllerConfig(self.ts, self.duration, self.controller, self.model)

    def with_overrides(
        self,
        *,
        controller: str | None = None,
        inertia_scale: float | None = None,
        ts: float | None = None,
        sensors: dict[str, Any] | None = None,
        controller_params: dict[str, Any] | None = None,
    ) -> Scenario:
        """The command-line overrides, validated like the file (``sensors``, ``controller_params``:
        keys of the ``sensors`` and ``controller`` sections)."""
        data: dict[str, Any] = {}
        if controller_params:
            data["controller"] = dict(controller_params)
        if controller is not None:
            data.setdefault("controller", {})["kind"] = controller
        if sensors:
            data["sensors"] = dict(sensors)
        if inertia_scale is not None:
            data["plant"] = {"inertia_scale": inertia_scale}
        if ts is not None:
            data["ts"] = ts
        return Scenario.from_file(self._source.merged(data)) if data else self


def load_scenario(path: str | Path | None = None) -> Scenario:
    """The paper scenario, with the file at ``path`` (if any) merged over it."""
    return Scenario.from_file(load_file(path))
