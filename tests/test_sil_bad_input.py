"""Bad messages from a rogue node are refused with a warning; the SIL steps on unchanged."""

from __future__ import annotations

import json
import math
import re
import time

from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory

from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_msgs_py.runtime.launcher import SilConfig, SilRun, next_domain, ros_context, sil_env
from epw_sil.offline import run
from epw_sil.scenario import load_scenario

TS = 1_000_000
PLANT_TOPICS = (c.CLOCK, c.WHEEL_STATES, c.MOTOR_STATES, c.RIGHT_MOTOR_CURRENT,
                c.LEFT_MOTOR_CURRENT, c.ODOM, c.GRADE, c.RIGHT_MOTOR_VOLTAGE,
                c.LEFT_MOTOR_VOLTAGE)


def test_bad_messages_are_refused_and_the_run_goes_on(tmp_path):
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text("duration: 6.0\n")
    domain = next_domain()
    logs = tmp_path / "logs"
    logs.mkdir()
    ctx = ros_context(domain)
    node = Node("rogue", context=ctx)
    ex = EventsExecutor(context=ctx)
    ex.add_node(node)
    last: dict[str, bytes] = {}

    def keep(topic):
        return lambda data: last.__setitem__(topic, data)

    for spec in [*(c.TOPICS[t] for t in (*PLANT_TOPICS, c.WHEEL_REFERENCE)),
                 c.topic(c.PLANT_STATS)]:
        node.create_subscription(spec.msg_class, spec.name, keep(spec.name), spec.qos,
                                 raw=True)
    # publishing references makes this node a peer of the reference node's start-up
    # handshake (it waits until the node subscribes to the reference), and the plant is
    # started only once the node's subscriptions match: it sees the run from sample 0, and
    # its bursts come while the run goes (however fast that is).  Its cmd_voltage publisher
    # does not hold the plant up: the plant waits only for its commander (epw_controller)
    pubs = {t: node.create_publisher(c.TOPICS[t].msg_class, t, c.TOPICS[t].qos)
            for t in (c.STEERING_ANGLE, c.RIGHT_MOTOR_CMD_VOLTAGE, c.WHEEL_REFERENCE)}
    wrong_names = JointTrajectory()
    wrong_names.joint_names = ["front_wheel", "back_wheel"]
    sent = 0
    # the trajectory logs every rejection (NaN and inf are the same problem, throttled as one
    # by default); the plant keeps the default throttle (1 s per problem)
    cfg = SilConfig(scenario=scenario, record=False,
                    params={"trajectory": {"warn_period": 0.0}})
    try:
        with SilRun(cfg, logs, sil_env(logs, domain), start_plant=False) as sil:
            deadline = time.monotonic() + 90
            early = (pubs[c.STEERING_ANGLE], pubs[c.WHEEL_REFERENCE])  # (the plant: later)
            while min(p.get_subscription_count() for p in early) < 1:
                assert time.monotonic() < deadline, "the SIL nodes did not subscribe"
                ex.spin_once(timeout_sec=0.02)
            sil.start_plant()
            plant = sil.procs["plant"]
            next_burst = 0.0
            while plant.poll() is None and time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.001)
                now = codec.stamp_ns(last[c.WHEEL_STATES]) if c.WHEEL_STATES in last else 0
                if (now < 300 * TS or now > 4500 * TS or time.monotonic() < next_burst
                        or pubs[c.RIGHT_MOTOR_CMD_VOLTAGE].get_subscription_count() < 1):
                    continue
                next_burst = time.monotonic() + 0.02
                sent += 1
                steer = pubs[c.STEERING_ANGLE]
                for bad in (math.nan, math.inf, -math.inf, 9.0):
                    steer.publish(Float64(data=bad))
                cmd = pubs[c.RIGHT_MOTOR_CMD_VOLTAGE]
                cmd.publish(codec.command(now - 200 * TS, 0, 1.0, 2.0))  # stale
                cmd.publish(codec.command(now + 10_000 * TS, 0, 1.0, 2.0))  # future
                cmd.publish(codec.command(now, 0, math.nan, 0.0))  # NaN
                cmd.publish(codec.command(now, 0, 0.0, 1e9))  # 1e9 V, the current sample
                cmd.publish(codec.command(now, 0, 0.0, 1e9, 12345.0))  # a forged tag
                cmd.publish(codec.vector3_stamped(now, 0.0, 1e9))  # wrong frame id
                wrong_names.header.stamp.sec, wrong_names.header.stamp.nanosec = divmod(
                    now + 20 * TS, 1_000_000_000)
                pubs[c.WHEEL_REFERENCE].publish(wrong_names)
            codes = sil.wait(timeout=30)
            logs_text = {n: sil.log(n) for n in ("plant", "trajectory", "controller")}
            t_end = time.monotonic() + 2.0
            while time.monotonic() < t_end and (
                    c.WHEEL_STATES not in last
                    or codec.stamp_ns(last[c.WHEEL_STATES]) < 6000 * TS):
                ex.spin_once(timeout_sec=0.01)
    finally:
        node.destroy_node()
        ctx.try_shutdown()
    assert sent >= 3, ({k: codec.stamp_ns(v) for k, v in last.items()}, codes)
    assert codes == {"plant": 0, "trajectory": 0, "controller": 0}, logs_text
    assert not any("Traceback" in t for t in logs_text.values()), logs_text
    plant, traj, ctl = logs_text["plant"], logs_text["trajectory"], logs_text["controller"]
    assert re.search(r"steering_angle=nan: must be finite", traj), traj
    assert re.search(r"steering_angle=inf: must be finite", traj), traj
    assert "steering_angle=9.0 rad is out of range [-0.6, 0.6] rad" in traj, traj
    assert "keeping the scenario's steering profile" in traj
    # none of the rogue's commands carries the commander's tag: all refused, counted
    refused = "right_motor/cmd_voltage: command refused: not from the commander"
    assert refused in plant, plant
    assert 1 <= plant.count(refused) < sent  # throttled
    assert "message rejected (header.frame_id='': must be 'right_motor')" in plant, plant
    drive = json.loads(sil.timing_file.read_text())["drive"]
    assert drive["state"] == "running"
    assert drive["counters"]["refused"] == 5 * sent, drive
    assert drive["counters"]["malformed"] == sent, drive
    assert "wheel_reference: message rejected (joint_names=['front_wheel', 'back_wheel']" in ctl
    assert "done: 6001 samples" in plant
    # nothing bad got through: the last state is the offline run's, bit for bit
    recs = []
    run(load_scenario(scenario), recs.append)
    got = codec.decode_wheel_states(last[c.WHEEL_STATES])
    assert got == (6000 * TS, recs[-1].out.wheel_angle, recs[-1].out.wheel_speed)
