"""The controller's part of a scenario: sample grid, controller section, its model of the plant.

Parsed from the merged scenario mapping (``epw_core.scenario_file``); ``build`` makes the
SMC / FSMC.  Its Table 1 parameters are the nominal model the control law uses: the paper's
Table 1 with the section's ``model`` overrides, never the plant's true ``plant.params`` (the
controller node may be given others as ``params.*``).  Pure: no middleware.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from epw_controller.smc import ControllerParams, SlidingModeController
from epw_core.scenario_file import SampleGrid, ScenarioFile, parsing
from epw_plant.config import nominal_table1
from epw_plant.params import EPWParams

# the law's tunables and its nominal model (Table 1 overrides)
CONTROLLER_KEYS = frozenset(f.name for f in dataclasses.fields(ControllerParams)) | {"model"}


@dataclass(frozen=True)
class ControllerConfig(SampleGrid):
    """What the controller needs of a scenario. Times in s."""

    controller: ControllerParams
    params: EPWParams  # the nominal model of the law

    @classmethod
    def from_file(cls, scenario: ScenarioFile) -> ControllerConfig:
        """The controller's sections of ``scenario`` (ScenarioError naming key, value, rule)."""
        section = scenario.section("controller", CONTROLLER_KEYS)
        section.pop("model", None)
        ts, duration = scenario.grid()
        with parsing():
            controller = ControllerParams(**section)
        return cls(ts, duration, controller, nominal_table1(scenario))

    def build(self) -> SlidingModeController:
        """The controller of this scenario."""
        return SlidingModeController(self.params, self.controller, self.ts)
