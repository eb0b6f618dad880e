"""The nodes' command line: --help, unknown parameter names, bad --params-file."""

from __future__ import annotations

import subprocess
import sys

import pytest

from epw_controller import node as controller_node
from epw_nodekit.params import (
    ROS_OWN_PARAMETERS,
    Spec,
    StartupError,
    check_overrides,
    closest_name,
    format_help,
    help_specs,
    non_ros_args,
    params_file_problem,
    params_files,
    rcl_error_text,
    spec_help,
    unknown_parameters,
    wants_help,
)
from epw_plant import node as plant_node
from epw_recorder import node as record
from epw_sil.launcher import next_domain, ros_context, sil_env
from epw_trajectory import node as trajectory_node

PLANT_NAMES = [s.name for s in help_specs(plant_node.param_specs)]


# --- pure parts -----------------------------------------------------------------------------
def test_closest_name_finds_typos_and_missing_sections():
    assert closest_name("params.Rs", PLANT_NAMES) == "params.R_s"
    assert closest_name("R_s", PLANT_NAMES) == "params.R_s"
    assert closest_name("plant.inertiascale", PLANT_NAMES) == "plant.inertia_scale"
    assert closest_name("zzzzzz", PLANT_NAMES) is None


def test_unknown_overrides_are_refused_with_the_closest_name():
    known = [*PLANT_NAMES, *ROS_OWN_PARAMETERS]
    assert unknown_parameters(["ts", "params.Rs", "use_sim_time", "foo"], known) == [
        "params.Rs", "foo"]
    check_overrides(["ts", "use_sim_time", "start_type_description_service"], known)
    with pytest.raises(StartupError) as err:
        check_overrides(["params.Rs", "foo"], known)
    assert str(err.value) == ("parameter params.Rs: not a parameter of this node; did you "
                              "mean params.R_s? (and 1 more unknown)")
    with pytest.raises(StartupError, match=r"parameter zzzzzz: .*; --help lists them$"):
        check_overrides(["zzzzzz"], known)


def test_help_is_asked_for_outside_ros_args_only():
    assert wants_help(["--help"]) and wants_help(["-h", "--ros-args", "-p", "a:=1"])
    assert not wants_help(["--ros-args", "-p", "a:=1"])
    assert not wants_help(["--ros-args", "-r", "-h:=x"])  # (an argument inside --ros-args)
    assert wants_help(["--ros-args", "-p", "a:=1", "--", "-h"])
    assert non_ros_args(["--ros-args", "-p", "a:=1", "--", "x", "--ros-args", "-p"]) == ["x"]


def test_params_files_and_their_problems(tmp_path):
    args = ["--ros-args", "--params-file", "a.yaml", "-p", "x:=1", "--", "--params-file", "b"]
    assert params_files(args) == ["a.yaml"]
    good = tmp_path / "good.yaml"
    good.write_text("epw_plant:\n  ros__parameters:\n    ts: 0.002\n")
    assert params_file_problem(str(good)) is None
    assert params_file_problem(str(tmp_path / "none.yaml")) == (
        f"--params-file {tmp_path / 'none.yaml'}: no such file")
    bad = tmp_path / "bad.yaml"
    bad.write_text("epw_plant:\n  ros__parameters: [1,\n")
    assert params_file_problem(str(bad)).startswith(f"--params-file {bad}: not valid YAML at "
                                                    "line 3")
    flat = tmp_path / "flat.yaml"
    flat.write_text("ts: 0.002\n")
    assert "entry 'ts' must be {ros__parameters: {name: value}}" in params_file_problem(
        str(flat))
    assert "cannot read" in params_file_problem(str(tmp_path))  # a folder


def test_rcl_errors_lose_prefix_and_source_locations():
    raw = ("failed to initialize rcl: Couldn't parse parameter override rule: '-p a:=[1,'. "
           "Error: Error parsing an event, at /project/src/parse.c:935, at "
           "/project/src/rcl/arguments.c:352")
    assert rcl_error_text(raw) == ("Couldn't parse parameter override rule: '-p a:=[1,'. "
                                   "Error: Error parsing an event")


def test_help_lines_carry_unit_default_and_range():
    spec = Spec("params.R_s", 2.56, "ohm", "stator resistance", 0.00256, 2560.0)
    assert spec_help(spec) == ("  params.R_s [ohm]  default 2.56; a number in [0.00256, 2560] "
                               "ohm; read-only at run time\n      stator resistance")
    kind = Spec("controller.kind", "fsmc", "", "robust term", choices=("fsmc", "smc"),
                dynamic=True)
    assert "controller.kind  default 'fsmc'; one of fsmc, smc; may change at run time" in \
        spec_help(kind)
    text = format_help("epw_x", "The x node.\n\nMore.", [spec, kind], scenario=False)
    assert text.splitlines()[0].startswith("usage: python -m epw_x [-h] [--ros-args")
    assert "The x node." in text and "More." not in text
    assert "paper scenario" not in text


@pytest.fixture
def ctx():
    c = ros_context(next_domain())
    yield c
    c.try_shutdown()


@pytest.mark.parametrize("module", [plant_node, controller_node, trajectory_node])
def test_help_lists_exactly_what_the_node_declares(ctx, module):
    """(the unknown-name check before the node exists relies on this)"""
    cls = {plant_node: "PlantNode", controller_node: "ControllerNode",
           trajectory_node: "TrajectoryNode"}[module]
    node = getattr(module, cls)(context=ctx)
    try:
        declared = set(node._parameters) - set(ROS_OWN_PARAMETERS)
    finally:
        node.destroy_node()
    assert declared == {s.name for s in help_specs(module.param_specs)}


def test_recorder_help_lists_what_it_declares(ctx, tmp_path):
    node = record.RecorderNode(context=ctx, cli_args=["--ros-args", "-p",
                                                      f"out:={tmp_path / 'bag'}"])
    try:
        declared = set(node._parameters) - set(ROS_OWN_PARAMETERS)
    finally:
        node.writer.close()
        node.destroy_node()
    assert declared == {s.name for s in record.own_specs()}


# --- as processes ---------------------------------------------------------------------------
def _run(tmp_path, module, *args):
    env = sil_env(tmp_path, next_domain())
    return subprocess.run([sys.executable, "-m", module, *args], env=env, cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize(("module", "flag", "expected"), [
    ("epw_plant", "--help", "  params.R_s [ohm]  default 2.56; a number in [0.00256, 2560] ohm"),
    ("epw_controller", "-h",
     "  controller.kind  default 'fsmc'; one of fsmc, smc, ifsmc; may change"),
    ("epw_trajectory", "--help", "  trajectory.cruise_speed [m/s]  default 2.3; a number in"),
    ("epw_recorder", "--help",
     "  compression  default 'zstd'; one of zstd, lz4, none"),
])
def test_help_prints_every_parameter_and_exits_0(tmp_path, module, flag, expected):
    p = _run(tmp_path, module, flag)
    assert p.returncode == 0, p.stderr
    assert expected in p.stdout, p.stdout
    assert p.stdout.startswith(f"usage: python -m {module} [-h]")
    assert p.stderr == ""  # no ROS started: no log line
    if module != "epw_recorder":
        assert "  scenario  default ''" in p.stdout and "  ts [s]  default 0.001" in p.stdout
    assert not list(tmp_path.glob("bags"))


@pytest.mark.parametrize(("module", "args", "expected"), [
    ("epw_plant", ["-p", "params.Rs:=2.7"],
     "epw_plant: error: parameter params.Rs: not a parameter of this node; did you mean "
     "params.R_s?"),
    ("epw_recorder.node", ["-p", "outt:=x"],
     "epw_recorder: error: parameter outt: not a parameter of this node; did you mean out?"),
    ("epw_controller", ["--params-file", "{tmp}/p.yaml"],
     "epw_controller: error: parameter controller.kd: not a parameter of this node; did you "
     "mean controller.kind?"),
    ("epw_plant", ["--params-file", "{tmp}/none.yaml"],
     "epw_plant: error: --params-file {tmp}/none.yaml: no such file"),
    ("epw_trajectory", ["--params-file", "{tmp}/bad.yaml"],
     "epw_trajectory: error: --params-file {tmp}/bad.yaml: not valid YAML"),
    ("epw_plant", ["-p", "a:=[1,"],
     "epw_plant: error: command line: Couldn't parse parameter override rule: '-p a:=[1,'"),
])
def test_unknown_names_and_bad_params_files_end_the_node_with_one_line(tmp_path, module, args,
                                                                       expected):
    (tmp_path / "p.yaml").write_text("epw_controller:\n  ros__parameters:\n"
                                     "    use_sim_time: true\n    controller.kd: smc\n")
    (tmp_path / "bad.yaml").write_text("epw_trajectory:\n  ros__parameters: {lead: 3\n")
    args = [a.format(tmp=tmp_path) for a in args]
    p = _run(tmp_path, module, "--ros-args", *args)
    assert p.returncode == 2, p.stderr
    assert p.stderr.startswith(expected.format(tmp=tmp_path)), p.stderr
    assert len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert not (tmp_path / "bags").exists() and not (tmp_path / "x").exists()


def test_arguments_outside_ros_args_are_refused(tmp_path):
    p = _run(tmp_path, "epw_plant", "--inertia-scale", "2")
    assert p.returncode == 2
    assert p.stderr.strip() == ("epw_plant: error: unrecognized arguments: --inertia-scale 2 "
                                "(parameters go after --ros-args; --help lists them)")



@pytest.mark.parametrize("module", ["epw_plant", "epw_controller", "epw_trajectory"])
def test_record_dir_is_a_parameter_and_a_bad_one_ends_the_node_with_one_line(tmp_path,
                                                                             module):
    p = _run(tmp_path, module, "--help")
    assert p.returncode == 0 and "  record_dir  default ''" in p.stdout, p.stdout
    in_the_way = tmp_path / "parts"
    in_the_way.write_text("a file, not a folder")
    p = _run(tmp_path, module, "--ros-args", "-p", f"record_dir:={in_the_way}")
    assert p.returncode == 2, p.stderr
    assert p.stderr.startswith(f"{module}: error: parameter record_dir='{in_the_way}': "
                               f"{in_the_way / module}: cannot create bag folder"), p.stderr
    assert len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert in_the_way.read_text() == "a file, not a folder"
