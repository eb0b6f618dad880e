"""The reference node's part of a scenario: sample grid, centre profile, steering, geometry.

Parsed from the merged scenario mapping (``epw_core.scenario_file``); ``build`` makes the
reference generator (electronic differential).  Pure: no middleware.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from epw_core.scenario_file import SampleGrid, ScenarioError, ScenarioFile, parsing
from epw_core.signals import PiecewiseLinear
from epw_plant.config import nominal_table1
from epw_plant.params import EPWParams
from epw_trajectory.differential import ReferenceGenerator
from epw_trajectory.quintic import CentreProfile
from epw_trajectory.steering import SteeringParams

TRAJECTORY_KEYS = frozenset({"distance", "duration", "cruise_speed"})
STEERING_KEYS = frozenset({"points_deg", "points", "rate_max", "delta_max", "omega_n"})


@dataclass(frozen=True)
class TrajectoryConfig(SampleGrid):
    """What the reference node needs of a scenario. Times in s, angles in rad."""

    trajectory: CentreProfile
    steering: PiecewiseLinear  # steering command δ_cmd(t), rad
    steering_shaper: SteeringParams
    params: EPWParams  # nominal Table 1, controller.model (the generator uses L, l; angles R)

    @classmethod
    def from_file(cls, scenario: ScenarioFile) -> TrajectoryConfig:
        """The reference's sections of ``scenario`` (ScenarioError naming key, value, rule)."""
        tr = scenario.section("trajectory", TRAJECTORY_KEYS)
        st = scenario.section("steering", STEERING_KEYS)
        with parsing():
            trajectory = CentreProfile(**tr)
        ts, duration = scenario.grid()
        if "points_deg" in st and "points" in st:
            raise ScenarioError("scenario steering: give points_deg or points (rad), not both")
        with parsing():
            if "points_deg" in st:
                steering = PiecewiseLinear.from_points(st.pop("points_deg"), math.pi / 180.0)
            else:
                steering = PiecewiseLinear.from_points(st.pop("points", []))
            shaper = SteeringParams(**st)
        return cls(ts, duration, trajectory, steering, shaper, nominal_table1(scenario))

    def build(self) -> ReferenceGenerator:
        """The reference generator of this scenario."""
        p = self.params
        return ReferenceGenerator(self.trajectory, self.steering_shaper, p.L, p.l, self.ts)
