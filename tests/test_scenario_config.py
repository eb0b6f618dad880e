"""The scenario file and the part configs each node builds from it (no middleware)."""

from __future__ import annotations

import ast
import dataclasses
import math
from pathlib import Path

import pytest

from epw_controller.config import ControllerConfig
from epw_controller.smc import ControllerParams
from epw_core.errors import EpwError
from epw_core.scenario_file import ScenarioError, load_file, paper_data, paper_default
from epw_plant.config import PlantConfig
from epw_plant.drive import DEFAULT_V_LIMIT, DriveParams
from epw_plant.integrator import PlantStepper
from epw_plant.model import PlantModel
from epw_plant.params import EPWParams
from epw_plant.sensors import SensorParams
from epw_sim.scenario import load_scenario
from epw_trajectory.config import TrajectoryConfig
from epw_trajectory.quintic import CentreProfile
from epw_trajectory.steering import SteeringParams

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


def test_the_controller_model_and_the_plant_truth_are_apart(tmp_path):
    """plant.params is the truth (the plant only); controller.model the nominal Table 1 of
    the controller and the reference generator (default: the paper's)."""
    path = tmp_path / "s.yaml"
    path.write_text("plant: {params: {M: 250.0, R: 0.18}}\ncontroller: {model: {R_s: 2.7}}\n")
    scn = load_scenario(path)
    f = load_file(path)
    assert PlantConfig.from_file(f).params == EPWParams(M=250.0, R=0.18)
    assert ControllerConfig.from_file(f).params == EPWParams(R_s=2.7)
    assert TrajectoryConfig.from_file(f).params == EPWParams(R_s=2.7)
    assert scn.params.M == 250.0 and scn.model.M == 210.0 and scn.model.R_s == 2.7
    assert scn.controller_config.build().model.R_s == 2.7
    assert scn.plant_config.build()[0].model.params.R == 0.18
    # a file's controller.model replaces the base one whole, as plant.params does
    assert f.merged({"controller": {"model": {"M": 1.0}}}).data["controller"]["model"] == {
        "M": 1.0}
    assert load_scenario().model == load_scenario().params == EPWParams()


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
    ("plant: {substep: 2}\n", PlantConfig, "scenario plant: unknown key 'substep'"),
    ("grade: {points: 3}\n", PlantConfig, "scenario: "),
    ("steering: {points: [], points_deg: []}\n", TrajectoryConfig, "not both"),
    ("trajectory: {cruise_speed: 9.0}\n", TrajectoryConfig, "trajectory cruise_speed=9.0"),
    ("controller: {kind: pid}\n", ControllerConfig, "controller kind='pid'"),
    ("controller: {gain: 3}\n", ControllerConfig, "scenario controller: unknown key 'gain'"),
    ("plant: {params: {R_s: 0}}\n", PlantConfig, "R_s"),
    ("controller: {model: {R_s: 0}}\n", ControllerConfig, "R_s"),
    ("controller: {model: {Rs: 2}}\n", TrajectoryConfig, "unknown parameter(s) Rs"),
    ("controller: {model: 3}\n", ControllerConfig, "controller.model=3: must be a mapping"),
    ("sensors: {delay_samples: -1}\n", PlantConfig, "sensors delay_samples=-1: must be an "
     "integer in [0, 1000]"),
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


# --- defaults in one place: the paper file -------------------------------------------------
# Each core dataclass whose fields are a scenario section takes its defaults from that section.
SECTION_CLASSES = {CentreProfile: "trajectory", SteeringParams: "steering",
                   ControllerParams: "controller", SensorParams: "sensors"}
# the steering command, not shaper limits; the controller's nominal Table 1
PARSED_BY_THE_CONFIG = {"steering": {"points_deg"}, "controller": {"model"}}
# Names that hold a scenario value under another name (key path in the paper file).
ALIASES = {"v_limit": ("plant", "v_bus_limit"), "DEFAULT_V_LIMIT": ("plant", "v_bus_limit"),
           "DEFAULT_MAX_DEG": ("steering", "delta_max")}
# Literal defaults named like a scenario key that are not the scenario's value (and why).
NOT_SCENARIO_VALUES = {
    ("epw_plant/model.py", "inertia_scale"):
        "the identity scale: PlantModel() is Table 1 on flat ground, not the paper scenario",
    ("epw_plant/chassis.py", "inertia_scale"):
        "the identity scale: Chassis.from_params(p) is Table 1's chassis, as PlantModel()",
    ("epw_msgs_py/codec/markers.py", "points"):
        "a visualization_msgs Marker's points (the path drawn), not the grade's",
    ("epw_sil/faults/hostile.py", "seed"):
        "the drill's rogue publisher's random stream, not the sensors' noise",
}
ROOT = Path(__file__).resolve().parent.parent
PACKAGES = sorted(p.parent.name for p in ROOT.glob("epw_*/__init__.py"))
"""Every top-level package of the project."""



def _same(a, b) -> bool:
    return type(a) is type(b) and a == b


def test_the_cores_dataclass_defaults_are_the_paper_files():
    paper = paper_data()
    for cls, name in SECTION_CLASSES.items():
        fields = {f.name: f.default for f in dataclasses.fields(cls)}
        assert set(fields) == set(paper[name]) - PARSED_BY_THE_CONFIG.get(name, set()), cls
        for key, default in fields.items():
            assert _same(default, paper[name][key]), (cls.__name__, key, default)
        assert cls() == dataclasses.replace(cls(), **{k: paper[name][k] for k in fields})
    v_bus = paper["plant"]["v_bus_limit"]
    assert _same(DEFAULT_V_LIMIT, v_bus) and _same(DriveParams().v_limit, v_bus)
    assert DriveParams().v_fault == 2 * v_bus


def _scenario_keys(data: dict, prefix: tuple[str, ...] = ()) -> dict[str, tuple[str, ...]]:
    """Leaf key name -> its path in the paper file."""
    out: dict[str, tuple[str, ...]] = {}
    for key, val in data.items():
        if isinstance(val, dict):
            out.update(_scenario_keys(val, (*prefix, key)))
        else:
            out[key] = (*prefix, key)
    return out


def _defaults(tree: ast.Module):
    """(name, default expression) of module- and class-level assignments and of function
    arguments, anywhere in the module (not local variables)."""
    bodies = [tree.body] + [n.body for n in ast.walk(tree) if isinstance(n, ast.ClassDef)]
    for body in bodies:
        for st in body:
            if isinstance(st, ast.AnnAssign) and isinstance(st.target, ast.Name) and st.value:
                yield st.target.id, st.value
            elif isinstance(st, ast.Assign):
                yield from ((t.id, st.value) for t in st.targets if isinstance(t, ast.Name))
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            a = fn.args
            pos = a.posonlyargs + a.args
            yield from ((p.arg, d) for p, d in zip(pos[len(pos) - len(a.defaults):], a.defaults))
            yield from ((p.arg, d) for p, d in zip(a.kwonlyargs, a.kw_defaults) if d)


def _restates(expr: ast.expr) -> bool:
    """A literal (not None) or an expression with a number in it (``math.degrees(0.6)``)."""
    try:
        return ast.literal_eval(expr) is not None
    except ValueError:
        return any(isinstance(n, ast.Constant) and type(n.value) in (int, float)
                   for n in ast.walk(expr))


def test_no_scenario_value_is_restated_as_a_literal_default():
    names = {**_scenario_keys(paper_data()), **ALIASES}
    dirs = [*PACKAGES, "scripts", "examples", "benchmarks"]
    files = sorted(p for d in dirs for p in (ROOT / d).rglob("*.py"))
    found = []
    for path in files:
        rel = path.relative_to(ROOT).as_posix()
        for name, expr in _defaults(ast.parse(path.read_text(encoding="utf-8"))):
            if name in names and (rel, name) not in NOT_SCENARIO_VALUES and _restates(expr):
                found.append(f"{rel}: {name} = {ast.unparse(expr)} (scenario "
                             f"{'.'.join(names[name])}: use scenario_file.paper_default)")
    assert not found, "\n".join(found)
    assert len(files) > 50


def test_paper_default_names_a_missing_key():
    assert paper_default("plant", "substeps") == 2 and paper_default("ts") == 0.001
    with pytest.raises(ScenarioError, match="no key 'controller.gain'"):
        paper_default("controller", "gain")
    with pytest.raises(ScenarioError, match="no key 'ts.x'"):
        paper_default("ts", "x")
    paper_default("steering", "points_deg").clear()  # a copy: the next caller sees the file
    assert paper_data()["steering"]["points_deg"] == paper_default("steering", "points_deg")
    assert paper_default("steering", "points_deg")
