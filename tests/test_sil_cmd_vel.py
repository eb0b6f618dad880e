"""Free driving: /epw/cmd_vel (TwistStamped) from a separate node drives the lockstep SIL;
with the run's key only signed commands drive (forged ones are refused and counted).

The test node paces the lockstep plant as a recorder does (``pacing.PlantPacer``) and sends a
command every :data:`CMD_EVERY` samples of simulated time: the reference node's 0.5 s
command watchdog stays fed however slowly the test node runs."""

from __future__ import annotations

import time

from pacing import PLANT_PARAMS, PlantPacer
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node

from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_msgs_py.auth import KEY_ENV, CommandAuth, SenderClock
from epw_plant.params import EPWParams
from epw_sil.launcher import SilConfig, SilRun, next_domain, ros_context, sil_env

CMD_EVERY = 20  # samples of simulated time between two commands


def test_cmd_vel_drives_the_chair_on_a_smooth_limited_reference(tmp_path):
    scenario = tmp_path / "free.yaml"
    scenario.write_text("duration: 6.0\ngrade:\n  points: [[0.0, 0.0]]\n")
    domain = next_domain()
    logs = tmp_path / "logs"
    logs.mkdir()
    ctx = ros_context(domain)
    node = Node("cmd_vel_test", context=ctx)
    ex = EventsExecutor(context=ctx)
    ex.add_node(node)
    refs: dict[int, tuple] = {}
    states: dict[int, tuple] = {}

    def on_ref(data: bytes) -> None:
        msg = codec.decode_wheel_reference(data, 1_000_000)
        refs[msg[0]] = msg

    def on_ws(data: bytes) -> None:
        msg = codec.decode_wheel_states(data)
        states[msg[0]] = msg

    for topic, cb in ((c.WHEEL_REFERENCE, on_ref), (c.WHEEL_STATES, on_ws)):
        spec = c.topic(topic)
        node.create_subscription(spec.msg_class, topic, cb, spec.qos, raw=True)
    spec = c.topic(c.CMD_VEL)
    pub = node.create_publisher(spec.msg_class, c.CMD_VEL, spec.qos)
    env = sil_env(logs, domain)
    auth, stamp = CommandAuth(env[KEY_ENV]), SenderClock()
    pacer = PlantPacer(node, {c.WHEEL_STATES}, auth)

    def cmd() -> bytes:  # signed, stamped with this node's wall clock
        return codec.cmd_vel(stamp(), 1.0, 0.5, auth)
    forged = (codec.cmd_vel(0, 3.0, -1.0),  # untagged, "now"
              codec.cmd_vel(stamp() + 10**12, 3.0, -1.0, CommandAuth("cd" * 16)))
    cfg = SilConfig(scenario=scenario, record=False, params={
        "trajectory": {"mode": "cmd_vel"},
        "plant": PLANT_PARAMS})
    try:
        with SilRun(cfg, logs, env, start_plant=False) as sil:
            deadline = time.monotonic() + 60
            while pub.get_subscription_count() < 1 or node.count_publishers(c.WHEEL_REFERENCE) < 1:
                assert time.monotonic() < deadline, sil.log("trajectory")
                ex.spin_once(timeout_sec=0.02)
            for _ in range(20):
                pub.publish(cmd())
                ex.spin_once(timeout_sec=0.01)
            sil.start_plant()
            plant = sil.procs["plant"]
            next_cmd = -1
            while plant.poll() is None and time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.002)
                newest = max(states, default=-1)
                if newest >= next_cmd:  # keeps the 0.5 s (sim time) watchdog fed
                    pub.publish(cmd())
                    for data in forged:  # refused: the chair keeps to the signed command
                        pub.publish(data)
                    next_cmd = newest + CMD_EVERY * 1_000_000
                pacer.ack(newest)
            codes = sil.wait(timeout=30)
            assert codes["plant"] == 0, sil.log("plant")
            log = sil.log("trajectory")
            t_end = time.monotonic() + 2.0
            while time.monotonic() < t_end and len(states) < 6001:
                ex.spin_once(timeout_sec=0.01)
    finally:
        node.destroy_node()
        ctx.try_shutdown()
    p = EPWParams()
    late = [s for s in refs if s >= 5_000_000_000 and s in states]
    assert len(late) > 100, (len(refs), len(states), min(refs, default=None),
                             max(states, default=None), sil.log("trajectory")[-2000:])
    for s in late:
        _, _, (_, (vr, vl), _), _ = refs[s]
        v = 0.5 * (vr + vl) * p.R
        w = (vr - vl) * p.R / p.L
        assert abs(v - 1.0) < 0.05 and abs(w - 0.5) < 0.03, (s, v, w)
        _, _, (wr, wl) = states[s]
        assert wr > wl  # ω > 0 turns left: the right wheel runs faster
        assert abs(wr - vr) < 0.01 * abs(vr)  # the controller tracks the free-drive reference
    # smooth and limited: the reference acceleration stays within the free-drive bound
    acc = [max(abs(a) for a in refs[s][2][2]) * p.R for s in sorted(refs)]
    assert max(acc) < 1.6
    assert "cmd_vel: message refused: twist.angular.x (tag)" in log, log
