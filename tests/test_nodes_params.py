"""Parameters of the nodes: descriptors, start-up validation, run-time refusal."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from epw_controller.node import ControllerNode
from epw_plant.node import PlantNode
from epw_plant.params import EPWParams
from epw_sil.launcher import ROOT, next_domain, ros_context, sil_env
from epw_trajectory.node import TrajectoryNode


@pytest.mark.parametrize(
    ("module", "args", "expected"),
    [
        ("epw_plant", ["-p", "plant.inertia_scale:=-1.0"],
         "parameter plant.inertia_scale=-1.0: must be a number in [0.01, 100]"),
        ("epw_plant", ["-p", "params.R_s:=.nan"],
         "parameter params.R_s=nan: must be a number in [0.00256, 2560] ohm"),
        ("epw_controller", ["-p", "controller.kind:=pid"],
         "parameter controller.kind='pid': must be one of fsmc, smc"),
        ("epw_trajectory", ["-p", "steering.delta_max:=fast"],
         "parameter steering.delta_max='fast': must be a number in [0.001, 1.5] rad"),
        ("epw_trajectory", ["-p", "trajectory.cruise_speed:=1.0"],
         "trajectory cruise_speed=1.0 m/s: must lie in (1.548, 3.096) m/s"),
        ("epw_plant", ["-p", "scenario:=/no/such.yaml"],
         "parameter scenario='/no/such.yaml': scenario file /no/such.yaml: cannot read"),
        ("epw_controller", ["-p", "cpu_affinity:=4096"],
         "parameter cpu_affinity='4096': must be comma-separated CPU numbers among ["),
        ("epw_recorder.node", ["-p", "cpu_affinity:=zero"],
         "parameter cpu_affinity='zero': must be comma-separated CPU numbers among ["),
    ],
)
def test_bad_start_up_parameter_ends_the_node_with_one_message(tmp_path, module, args,
                                                               expected):
    env = sil_env(tmp_path, next_domain())
    p = subprocess.run([sys.executable, "-m", module, "--ros-args", *args], env=env,
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    assert expected in p.stderr, p.stderr
    assert "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1, p.stderr


def test_recorder_refuses_an_existing_bag_folder(tmp_path):
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "x").write_text("keep")
    env = sil_env(tmp_path, next_domain())
    p = subprocess.run([sys.executable, "-m", "epw_recorder.node", "--ros-args", "-p",
                        f"out:={tmp_path / 'bag'}"], env=env, cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 2
    assert "parameter out=" in p.stderr and "already exists" in p.stderr, p.stderr
    assert (tmp_path / "bag" / "x").read_text() == "keep"


@pytest.fixture
def ctx():
    c = ros_context(next_domain())
    yield c
    c.try_shutdown()


def test_descriptors_carry_units_and_ranges(ctx):
    node = PlantNode(context=ctx, cli_args=["--ros-args", "-p", "plant.inertia_scale:=2"])
    try:
        d = node.describe_parameter("params.R_s")
        assert "ohm" in d.description and d.read_only
        assert d.floating_point_range[0].from_value == pytest.approx(EPWParams().R_s / 1000)
        assert node.describe_parameter("params.P").integer_range[0].from_value == 1
        assert node.describe_parameter("rtf").read_only is False
        assert all(node.has_parameter(f"params.{n}") for n, *_ in EPWParams.describe())
        # an integer for a double parameter is taken as the double
        assert node.get_parameter("plant.inertia_scale").value == 2.0
        assert node.scn.inertia_scale == 2.0
    finally:
        node.destroy_node()


def test_run_time_changes_are_validated(ctx):
    node = ControllerNode(context=ctx)
    try:
        res = node.set_parameters([Parameter("controller.k_right", value=-5.0)])[0]
        assert not res.successful
        # (rclpy's own range check of the descriptor answers first)
        assert "controller.k_right" in res.reason and "Min: 0.001, Max: 10000" in res.reason
        assert node.get_parameter("controller.k_right").value == 20.0
        res = node.set_parameters([Parameter("controller.fuzzy_u_max", value=float("inf"))])[0]
        assert not res.successful and node.get_parameter("controller.fuzzy_u_max").value == 6.0
        res = node.set_parameters([Parameter("controller.kind", value="pid")])[0]
        assert not res.successful and "must be one of fsmc, smc" in res.reason
        assert node.get_parameter("controller.kind").value == "fsmc"
        res = node.set_parameters([Parameter("ts", value=0.002)])[0]
        assert not res.successful and "read-only" in res.reason
        assert node.get_parameter("ts").value == 0.001
        res = node.set_parameters([Parameter("controller.kind", value="smc")])[0]
        assert res.successful
        assert node.ctl.params.kind == "smc" and node.ctl.fuzzy is None
    finally:
        node.destroy_node()


def test_set_parameters_over_ros_keeps_the_old_value(ctx):
    plant = TrajectoryNode(context=ctx)
    client_node = Node("param_client", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(plant)
    ex.add_node(client_node)
    try:
        client = AsyncParameterClient(client_node, "epw_trajectory")
        deadline = time.monotonic() + 20
        while not client.services_are_ready():
            assert time.monotonic() < deadline
            ex.spin_once(timeout_sec=0.05)
        fut = client.set_parameters([Parameter("warn_period", value=-1.0)])
        ex.spin_until_future_complete(fut, timeout_sec=20)
        res = fut.result().results[0]
        assert not res.successful and "warn_period" in res.reason
        fut = client.set_parameters([Parameter("warn_period", value=2.5)])
        ex.spin_until_future_complete(fut, timeout_sec=20)
        assert fut.result().results[0].successful
        assert plant.warn_period == 2.5
    finally:
        plant.destroy_node()
        client_node.destroy_node()


def test_use_sim_time_clock_follows_the_samples_without_a_second_clock_subscription(ctx):
    from epw_msgs_py import codec

    node = TrajectoryNode(context=ctx, cli_args=["--ros-args", "-p", "use_sim_time:=true"])
    try:
        # the time base is the plant's (verified) drive state; rclpy's TimeSource's /clock
        # subscription is gone
        assert not [s for s in node.subscriptions if s.topic_name == "/clock"]
        base = [s for s in node.subscriptions if s.topic_name == "/epw/drive/state"]
        assert len(base) == 1 and base[0].raw
        assert node.get_clock().ros_time_is_active
        node._ready = True  # (no peers in this test)
        zero = (0.0, 0.0)
        node._on_clock(codec.drive_state(1_234_000_000, zero, zero, zero, zero))
        assert node.get_clock().now().nanoseconds == 1_234_000_000
        assert node.clock.next == 1234 + node.lead + 1  # references computed lead samples ahead
    finally:
        node.destroy_node()
    plain = TrajectoryNode(context=ctx)  # without use_sim_time: the wall clock, untouched
    try:
        assert not plain.get_clock().ros_time_is_active
        plain.set_sim_time(5)
        assert plain.get_clock().now().nanoseconds > 10**18
    finally:
        plain.destroy_node()


def test_the_drills_watcher_subscribes_to_every_topic_the_plant_publishes(ctx):
    """(a plant with wait_for_subscribers waits on each of its topics: the drill's outside
    watcher must hold every one, or the fault's run never starts)"""
    from epw_sil.faults.probe import PLANT_TOPICS

    node = PlantNode(context=ctx)
    try:
        published = {p.topic_name for p in node.publishers} - {
            "/rosout", "/parameter_events", "/diagnostics"}
        assert published == set(PLANT_TOPICS)
    finally:
        node.destroy_node()
