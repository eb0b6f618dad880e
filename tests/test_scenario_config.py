"""The scenario file and the part configs each node builds from it (no middleware)."""

from __future__ import annotations

import math

import pytest

from epw_controller.config import ControllerConfig
from epw_msgs_py.errors import EpwError
from epw_msgs_py.scenario_file import ScenarioError, load_file, paper_data
from epw_plant.config import PlantConfig
from epw_plant.integrator import PlantStepper
from epw_plant.model import PlantModel
from epw_sil.scenario import load_scenario
from epw_trajectory.config import TrajectoryConfig

USER = """\
ts: 0.002
duration: 3.0
plant: {inertia_scale: 1.5, v_bus_limit: null, params_file: t1.yaml, params: {R_s: 2.7}}
steering: {points_deg: [[1.0, 0.0], [1.5, 10.0]], rate_max: 0.4}
controller: {kind: smc, k_left: 12.0}
"""


@pytest.fixture
def user_file(tmp_path):
    (tmp_path / "t1.yaml").write_text("M: 150.0\nR_s: 9.0\n")
    path = tmp_path / "s.yaml"
    path.write_text(USER)
    return path


def test_each_part_reads_its_sections_as_the_scenario_does(user_file):
    scn = load_scenario(user_file)
    f = load_file(user_file)
    assert PlantConfig.from_file(f) == scn.plant_config
    assert TrajectoryConfig.from_file(f) == scn.trajectory_config
    assert ControllerConfig.from_file(f) == scn.controller_config
    pl = scn.plant_config
    assert (pl.ts, pl.duration, pl.n_steps, pl.ts_ns) == (0.002, 3.0, 1500, 2_000_000)
    # params_file relative to the scenario file, then params over it
    assert (pl.params.M, pl.params.R_s, pl.inertia_scale, pl.v_bus_limit) == (150.0, 2.7, 1.5,
                                                                               None)
    assert scn.controller.kind == "smc" and scn.controller.k_left == 12.0
    assert scn.controller.k_right == 20.0  # (from the paper file)
    assert scn.steering(1.5) == pytest.approx(math.radians(10.0))
    assert scn.steering_shaper.rate_max == 0.4


def test_overrides_keep_the_files_folder_for_its_paths(user_file, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path.parent)  # (not the scenario's folder)
    scn = load_scenario(user_file).with_overrides(controller="fsmc", ts=0.001)
    assert scn.params.M == 150.0 and scn.ts == 0.001 and scn.controller.kind == "fsmc"


def test_sub_steps_come_from_the_scenario_file_only():
    assert paper_data()["plant"]["substeps"] == 2
    assert PlantConfig.from_file(load_file()).substeps == 2
    with pytest.raises(TypeError):
        PlantStepper(PlantModel(), 1e-3)


def test_the_parts_build_only_themselves():
    f = load_file()
    plant, sup = PlantConfig.from_file(f).build()
    assert plant.stepper.substeps == 2 and sup.p.v_limit == 150.0
    assert TrajectoryConfig.from_file(f).build().ts == 0.001
    assert ControllerConfig.from_file(f).build().fuzzy is not None  # fsmc


@pytest.mark.parametrize("text, part, needle", [
    ("ts: true\n", PlantConfig, "scenario ts=True: must be a finite number > 0"),
    ("duration: 0.0001\n", ControllerConfig, "scenario duration=0.0001 s: must be >= ts"),
    ("plant: {substeps: 2.0}\n", PlantConfig,
     "scenario plant.substeps=2.0: must be an integer >= 1"),
    ("plant: {inertia_scale: -1}\n", PlantConfig,
     "scenario plant.inertia_scale=-1: must be a finite number > 0"),
    ("plant: {substep: 2}\n", TrajectoryConfig, "scenario plant: unknown key 'substep'"),
    ("grade: {points: 3}\n", PlantConfig, "scenario: "),
    ("steering: {points: [], points_deg: []}\n", TrajectoryConfig, "not both"),
    ("trajectory: {cruise_speed: 9.0}\n", TrajectoryConfig, "trajectory cruise_speed=9.0"),
    ("controller: {kind: pid}\n", ControllerConfig, "controller kind='pid'"),
    ("controller: {gain: 3}\n", ControllerConfig, "scenario controller: unknown key 'gain'"),
    ("plant: {params: {R_s: 0}}\n", ControllerConfig, "R_s"),
    ("trajectroy: {}\n", None, "unknown key 'trajectroy'"),
])
def test_bad_sections_name_key_value_and_rule(tmp_path, text, part, needle):
    path = tmp_path / "s.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as err:
        f = load_file(path)
        part.from_file(f)
    assert needle in str(err.value)
    assert isinstance(err.value, EpwError)


def test_a_part_does_not_read_the_sections_of_the_others(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("controller: {gain: 3}\ntrajectory: {distance: -1}\n")
    assert PlantConfig.from_file(load_file(path)).substeps == 2
