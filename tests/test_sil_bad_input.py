"""Bad messages from a rogue node are refused with a warning; the SIL steps on unchanged."""

from __future__ import annotations

import json
import math
import re
import time

from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_msgs_py.auth import KEY_ENV, CommandAuth, SenderClock
from epw_sil.launcher import SilConfig, SilRun, next_domain, ros_context, sil_env
from epw_sim.offline import run
from epw_sim.scenario import load_scenario

TS = 1_000_000
# the controller's input (always published) and one view (published while subscribed): the
# rogue reads no more, so that it keeps up with the lockstep and bursts while the run goes
PLANT_TOPICS = (c.DRIVE_STATE, c.WHEEL_STATES)
# the lockstep runs at 2000+ samples/s, and the plant's command reader may match the rogue's
# writer only a second or two into the run on a loaded machine: a run long enough for the
# bursts to come while it goes, and at most BURSTS of them
DURATION_S = 12.0
N = round(DURATION_S * 1000)  # the last sample
BURSTS = 10


def test_bad_messages_are_refused_and_the_run_goes_on(tmp_path):
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text(f"duration: {DURATION_S}\n")
    domain = next_domain()
    logs = tmp_path / "logs"
    logs.mkdir()
    env = sil_env(logs, domain)
    # the rogue holds the run's key (an insider): it can tag one motor right, and a stamp
    auth = CommandAuth(env[KEY_ENV])
    stamp = SenderClock()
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
    # its bursts come while the run goes (however fast that is).  Its command publisher
    # does not hold the plant up: the plant waits only for its commander (epw_controller)
    pubs = {t: node.create_publisher(c.TOPICS[t].msg_class, t, c.TOPICS[t].qos)
            for t in (c.STEERING_ANGLE, c.DRIVE_COMMAND, c.WHEEL_REFERENCE)}
    wrong_names = JointTrajectory()
    wrong_names.joint_names = ["front_wheel", "back_wheel"]
    sent = 0
    # the trajectory logs every rejection (NaN and inf are the same problem, throttled as one
    # by default); the plant keeps the default throttle (1 s per problem)
    cfg = SilConfig(scenario=scenario, record=False,
                    params={"trajectory": {"warn_period": 0.0}})
    try:
        with SilRun(cfg, logs, env, start_plant=False) as sil:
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
                now = codec.stamp_ns(last[c.DRIVE_STATE]) if c.DRIVE_STATE in last else 0
                if (now < 300 * TS or now > N * TS - 1500 * TS or sent >= BURSTS
                        or time.monotonic() < next_burst
                        or pubs[c.DRIVE_COMMAND].get_subscription_count() < 1):
                    continue
                next_burst = time.monotonic() + 0.02
                sent += 1
                steer = pubs[c.STEERING_ANGLE]
                for bad in (math.nan, math.inf, -math.inf, 9.0):  # (signed: an insider)
                    steer.publish(codec.steering(stamp(), bad, auth))
                cmd = pubs[c.DRIVE_COMMAND]
                zero = (0.0, 0.0)
                # untagged or forged: refused (before the stamp is looked at)
                cmd.publish(codec.drive_command(now - 200 * TS, (1.0, 1.0), (2.0, 2.0)))  # stale
                cmd.publish(codec.drive_command(now + 10_000 * TS, (1.0, 1.0), (2.0, 2.0)))
                cmd.publish(codec.drive_command(now, (math.nan, 0.0), zero))  # NaN
                cmd.publish(codec.drive_command(now, zero, (1e9, 1e9)))  # 1e9 V, this sample
                cmd.publish(codec.drive_command(now, zero, (1e9, 1e9), (12345.0, 1.0)))
                # one motor's tag right, the other's forged: the whole message refused
                right = auth.tag(0, now, 0.0, 1e9)
                cmd.publish(codec.drive_command(now, zero, (1e9, 1e9), (right, 0.0)))
                # tags right, stamp a past sample's: stale (harmless values)
                old = now - 200 * TS
                cmd.publish(codec.drive_command(old, zero, zero, (auth.tag(0, old, 0.0, 0.0),
                                                                  auth.tag(1, old, 0.0, 0.0))))
                # another protocol version, other joint names: malformed
                for frame, names in (("epw_drive/1", c.MOTOR_JOINTS),
                                     (c.PROTOCOL, ("right_motor", "rear_motor"))):
                    bad = JointState(name=list(names), position=[0.0, 0.0],
                                     velocity=[1e9, 1e9], effort=[0.0, 0.0])
                    bad.header.frame_id = frame
                    bad.header.stamp.sec, bad.header.stamp.nanosec = divmod(now, 10**9)
                    cmd.publish(bad)
                wrong_names.header.stamp.sec, wrong_names.header.stamp.nanosec = divmod(
                    now + 20 * TS, 1_000_000_000)
                pubs[c.WHEEL_REFERENCE].publish(wrong_names)
            codes = sil.wait(timeout=30)
            logs_text = {n: sil.log(n) for n in ("plant", "trajectory", "controller")}
            t_end = time.monotonic() + 2.0
            while time.monotonic() < t_end and any(
                    t not in last or codec.stamp_ns(last[t]) < N * TS
                    for t in (c.DRIVE_STATE, c.WHEEL_STATES)):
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
    refused = "/epw/drive/cmd_voltage: command refused: not from the commander"
    assert refused in plant, plant
    assert 1 <= plant.count(refused) < sent  # throttled
    assert ("/epw/drive/cmd_voltage: message rejected (header.frame_id='epw_drive/1': must be "
            "the drive protocol version 'epw_drive/3' (command))") in plant, plant
    drive = json.loads(sil.timing_file.read_text())["drive"]
    assert drive["state"] == "running"
    # one count per message (both motors in it): 6 refused, 1 stale, 2 malformed a burst
    assert drive["counters"]["refused"] == 6 * sent, drive
    assert drive["counters"]["stale"] == sent, drive
    assert drive["counters"]["malformed"] == 2 * sent, drive
    assert drive["counters"]["future"] == drive["counters"]["invalid"] == 0, drive
    assert "wheel_reference: message rejected (joint_names=['front_wheel', 'back_wheel']" in ctl
    assert f"done: {N + 1} samples" in plant
    # nothing bad got through: the last state is the offline run's, bit for bit
    recs = []
    run(load_scenario(scenario), recs.append)
    o = recs[-1].out
    got = codec.decode_wheel_states(last[c.WHEEL_STATES])
    assert got == (N * TS, o.wheel_angle, o.wheel_speed)
    assert codec.decode_drive_state(last[c.DRIVE_STATE]) == (
        N * TS, o.wheel_angle, o.wheel_speed, o.i_d, o.i_q)
