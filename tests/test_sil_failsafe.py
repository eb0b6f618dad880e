"""The drive fails safe, faults injected from outside processes: a killed controller (real time
and lockstep), a restarted one, a killed reference node or recorder, an operator stop and the
brake release over the plant's services.

Runs record in-process (each node's bag part, merged when the run ends): the plant's part
holds every sample whatever happened to its peers; a killed node's part is merged as far as it
got (an incomplete part).  The recorder-process test runs with ``recorder="node"``."""

from __future__ import annotations

import json
import re
import signal
import time
from pathlib import Path

from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from epw_bag.opener import open_bag
from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_plant.drive import DriveParams
from epw_plant.node import FIRST_STEP
from epw_sil.faults.probe import PLANT_TOPICS
from epw_sil.launcher import SilConfig, SilRun, next_domain, ros_context, sil_env
from epw_sim.offline import run
from epw_sim.scenario import load_scenario

TS = 1_000_000


def _scenario(tmp: Path, text: str) -> Path:
    p = tmp / "scenario.yaml"
    p.write_text(text)
    return p


def _start(tmp: Path, scenario: Path, **kw) -> SilRun:
    logs = tmp / "logs"
    kw.setdefault("bag", tmp / "bag")
    return SilRun(SilConfig(scenario=scenario, **kw), logs, sil_env(logs, next_domain()))


def _until(pred, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < deadline, what
        time.sleep(0.01)


class SimClock:
    """The run's /clock seen from a test node: waits that are triggered by simulated time,
    not by the wall clock (a loaded machine runs the plant late, not the test early).

    A lockstep run can be over before a watcher is discovered: with ``hold`` it also
    subscribes to every topic of the plant, which, run with ``wait_for_subscribers``
    (:data:`HELD`), serves sample 0 only once the watcher is matched."""

    def __init__(self, sil: SilRun, hold: bool = False) -> None:
        from rosgraph_msgs.msg import Clock

        self.sil = sil
        self.ctx = ros_context(int(sil.env["ROS_DOMAIN_ID"]))
        self.node = Node("sim_clock_watcher", context=self.ctx)
        self.ex = EventsExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.t = -1.0

        def on_clock(msg: Clock) -> None:
            self.t = msg.clock.sec + msg.clock.nanosec * 1e-9

        # the newest clock only: a queue of 1,000 clocks a second, taken one per spin, would
        # show the test a time that lags the plant's more and more
        latest = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.node.create_subscription(Clock, c.CLOCK, on_clock, latest)
        for topic in PLANT_TOPICS if hold else ():
            if topic != c.CLOCK:
                spec = c.topic(topic)
                self.node.create_subscription(spec.msg_class, topic, lambda _d: None, spec.qos,
                                              raw=True)

    def wait_until(self, t_sim: float, timeout: float = 60.0) -> float:
        """Spin until the run's simulated time is at least ``t_sim`` s; the time seen."""
        deadline = time.monotonic() + timeout
        while self.t < t_sim:
            assert time.monotonic() < deadline, (
                f"the run did not reach t = {t_sim} s (clock seen: {self.t} s)\n" + "\n".join(
                    f"--- {n}.log (end)\n{self.sil.log(n)[-1500:]}" for n in self.sil.procs))
            self.ex.spin_once(timeout_sec=0.01)
        return self.t

    def close(self) -> None:
        self.node.destroy_node()
        self.ctx.try_shutdown()

    def __enter__(self) -> SimClock:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


HELD = {"wait_for_subscribers": 1, "recorder_window": 0}
"""Plant parameters of a lockstep run held for a :class:`SimClock` with ``hold``."""


def _kill_at(sil: SilRun, clock: SimClock, name: str, t_sim: float) -> float:
    """SIGKILL node ``name`` once the run's simulated time reaches ``t_sim`` s (mid-run
    whatever the machine's speed); returns the simulated time seen at the kill (s)."""
    t = clock.wait_until(t_sim)
    sil.procs[name].send_signal(signal.SIGKILL)
    return t


def _end(sil: SilRun, timeout: float = 120.0) -> dict[str, int | None]:
    """Wait for the plant, then stop the others (what is left of them) like SilRun.wait,
    and merge the bag parts."""
    sil.procs["plant"].wait(timeout=timeout)
    sil._stop(["trajectory", "controller"])
    sil._stop(["recorder"])
    sil.merge()
    return {n: p.returncode for n, p in sil.procs.items()}


def _incomplete(sil: SilRun) -> set[str]:
    """The bag parts merged incomplete (their node killed)."""
    assert sil.merge_report is not None, "no bag parts merged"
    return {name for name, _why in sil.merge_report.incomplete}


def _drive(sil: SilRun) -> dict:
    return json.loads(sil.timing_file.read_text())["drive"]


def _wheels(bag: Path) -> dict[int, tuple[tuple[float, float], tuple[float, float]]]:
    """Header stamp (ns) -> (wheel angles, wheel speeds) of every /epw/wheel_states."""
    out = {}
    with open_bag(bag) as b:
        for _, _, msg in b.decoded([c.WHEEL_STATES]):
            st = msg.header.stamp
            out[st.sec * 10**9 + st.nanosec] = (tuple(msg.position), tuple(msg.velocity))
    return out


def _last_command_s(bag: Path) -> float:
    """Stamp (s) of the last drive command the plant logged: when the controller died."""
    with open_bag(bag) as b:
        stamps = [codec.decode_drive_command(data)[0] for t, _lt, data in b.messages()
                  if t == c.DRIVE_COMMAND]
    return max(stamps) * 1e-9


def test_realtime_controller_killed_stops_the_chair_and_holds_it(tmp_path):
    # cruise at 2.3 m/s on the 10 % grade from 1.6 s to 4.4 s; the controller dies at 2.5 s
    # of the watcher's clock, which may lag the plant's: the kill's time is the drive's own
    # record (its last command), and the run leaves time to hold after a late kill
    scn_file = _scenario(tmp_path, "duration: 6.0\ntrajectory: {distance: 10.1, duration: "
                         "6.0}\ngrade: {points: [[0.5, 0.0], [1.0, 0.1]]}\nsteering: "
                         "{points_deg: [[0.0, 0.0]]}\n")
    rtf = 1.0
    with _start(tmp_path, scn_file, realtime=True, rtf=rtf,
                params={"plant": {"ack_timeout": 2.0}}) as sil:
        clock = SimClock(sil)
        try:
            clock.wait_until(2.5)  # (sim time: the kill lands at cruise whatever the load)
            sil.procs["controller"].send_signal(signal.SIGKILL)
        finally:
            clock.close()
        codes = _end(sil)
        d = _drive(sil)
        log = sil.log("plant")
    assert codes["plant"] == 4, log[-3000:]
    assert d["state"] == "held" and "command timeout" in d["fault"], d
    t_kill = _last_command_s(tmp_path / "bag")
    # (at cruise; the watcher saw 2.5 s before the kill, and a controller that stalled
    # just before it ends in the same command timeout)
    assert 1.8 < t_kill < 4.0, t_kill
    timeout = DriveParams().command_timeout
    # detected within the timeout of the last command (sim time; 0.3 s of wall-clock slack
    # for the samples the plant ran before the controller's last one reached it)
    assert t_kill < d["fault_t"] < t_kill + timeout + 0.3 * rtf, (t_kill, d)
    assert d["held_t"] - d["fault_t"] < 3.0, d
    w = _wheels(tmp_path / "bag")
    # the chair was driving at the kill: running, at cruise speed (the drive's own record)
    k_kill = round(t_kill * 1e3)
    assert 0.5 * (w[k_kill * TS][1][0] + w[k_kill * TS][1][1]) * 0.17 > 2.0, w[k_kill * TS]
    # the bag goes to the end, every sample: the plant records its own in-process (no
    # reader over DDS to lose samples while the killed controller still holds buffers)
    assert len(w) == 6001 and max(w) == 6000 * TS
    assert _incomplete(sil) == {"epw_controller"}  # killed: its part merged as far as it got
    s = {t: 0.5 * (p[0] + p[1]) * 0.17 for t, (p, _) in w.items()}
    s_max = max(s.values())
    assert s_max - s[max(s)] < 0.05  # rolled back less than 5 cm
    held_from = round(d["held_t"] * 1e9) + 200 * TS
    assert all(abs(v[0]) + abs(v[1]) < 1e-2 for t, (_, v) in w.items() if t > held_from)
    assert "SAFE STOP" in log and "parking brake holding" in log
    # real-time priority once the loop is closed: the start-up ran on the normal scheduler
    rt = re.search(r"rt_priority:? (SCHED_RR 10|10: not available)", log)
    assert rt is not None and log.index(FIRST_STEP) < rt.start(), log[:3000]


def test_lockstep_controller_killed_safe_state_to_the_end_nonzero_exit(tmp_path):
    scn_file = _scenario(tmp_path, "duration: 2.0\n")
    params = {"plant": {"peer_timeout": 1.0, "ack_timeout": 2.0, **HELD}}
    sil = _start(tmp_path, scn_file, params=params)
    with SimClock(sil, hold=True) as clock, sil:
        _kill_at(sil, clock, "controller", 0.8)
        codes = _end(sil)
        d = _drive(sil)
        log = sil.log("plant")
    assert codes["plant"] == 4 and "recorder" not in codes, log[-3000:]
    assert "peer lost: controller" in d["fault"] and "epw_controller" in d["fault"], d
    assert "lockstep: no command for t=" in log
    assert d["state"] == "held"
    assert len(_wheels(tmp_path / "bag")) == 2001  # simulated on to the end, all recorded
    assert _incomplete(sil) == {"epw_controller"}


def test_lockstep_controller_restarted_rejoins_with_the_offline_numbers(tmp_path):
    scn_file = _scenario(tmp_path, "duration: 2.0\n")
    # (a generous peer_timeout: a loaded machine may take seconds to start a Python node)
    params = {"plant": {"ack_timeout": 2.0, "peer_timeout": 30.0, **HELD}}
    sil = _start(tmp_path, scn_file, params=params)
    with SimClock(sil, hold=True) as clock, sil:
        _kill_at(sil, clock, "controller", 0.8)
        sil.procs["controller"].wait()
        sil.restart("controller")  # by hand, with the same key: it joins the running lockstep
        codes = _end(sil)
        log = sil.log("plant")
    assert codes == {"controller": 0, "trajectory": 0, "plant": 0}, (
        log[-3000:], sil.log("controller")[-3000:])
    # the restarted controller recorded a part of its own beside the killed one's
    assert {"epw_controller", "epw_controller.1"} <= set(sil.merge_report.parts)
    assert _incomplete(sil) == {"epw_controller"}
    recs = []
    run(load_scenario(scn_file), recs.append)
    got = _wheels(tmp_path / "bag")
    assert len(got) == 2001
    for r in recs:
        assert got[r.t_ns] == (r.out.wheel_angle, r.out.wheel_speed), r.k


def test_lockstep_reference_node_killed_is_named(tmp_path):
    scn_file = _scenario(tmp_path, "duration: 1.5\n")
    params = {"plant": {"peer_timeout": 1.0, "ack_timeout": 2.0, **HELD}}
    sil = _start(tmp_path, scn_file, record=False, params=params)
    with SimClock(sil, hold=True) as clock, sil:
        _kill_at(sil, clock, "trajectory", 0.5)
        codes = _end(sil)
        d = _drive(sil)
    assert codes["plant"] == 4
    assert "reference node lost" in d["fault"], d


def test_recorder_killed_never_stalls_the_plant(tmp_path):
    scn_file = _scenario(tmp_path, "duration: 3.0\n")
    # (held for the recorder and the watcher: two subscribers besides the SIL's own)
    params = {"plant": {"recorder_timeout": 1.0, "recorder_window": 50, "ack_timeout": 2.0,
                        "wait_for_subscribers": 2}}
    sil = _start(tmp_path, scn_file, recorder="node", params=params)
    with SimClock(sil, hold=True) as clock, sil:
        # (mid-run: a recorder dead before the reference node's start-up handshake matched
        # it holds that handshake until its DDS lease ends, and the plant stops safely)
        _kill_at(sil, clock, "recorder", 1.2)
        codes = _end(sil, timeout=60)
        d = _drive(sil)
        log = sil.log("plant")
    assert codes["plant"] == 0, log[-3000:]
    assert "recorder stalled" in log and d["recorder_lost"] and d["state"] == "running"
    assert "done: 3001 samples" in log
    assert sil.merge_report is None  # (the recorder process: no parts)


def _call(node: Node, ex: EventsExecutor, cli, timeout: float = 10.0) -> Trigger.Response:
    deadline = time.monotonic() + timeout
    while not cli.service_is_ready():
        assert time.monotonic() < deadline, f"{cli.srv_name}: no service"
        ex.spin_once(timeout_sec=0.05)
    fut = cli.call_async(Trigger.Request())
    while not fut.done():
        assert time.monotonic() < deadline, f"{cli.srv_name}: no answer"
        ex.spin_once(timeout_sec=0.05)
    return fut.result()


def test_operator_stop_then_release_over_the_services(tmp_path):
    # stop at 3 s, held about 1.5 s later, released: 8 s leaves the release call seconds
    # before the plant's end, however late a loaded machine answers.  At rtf 0.5 (2 ms of
    # wall time a sample): the services are what this tests; whether 1 kHz holds here is
    # benchmarks/bench_realtime.py's claim (a step that falls behind at rtf 1 trips the
    # command watchdog first, and the stop is then the watchdog's, not the operator's)
    scn_file = _scenario(tmp_path, "duration: 8.0\n")
    with _start(tmp_path, scn_file, realtime=True, rtf=0.5, record=False) as sil:
        clock = SimClock(sil)
        node, ex = clock.node, clock.ex
        stop = node.create_client(Trigger, c.SAFE_STOP)
        release = node.create_client(Trigger, c.RELEASE_BRAKE)
        try:
            _until(lambda: "step 0" in sil.log("plant"), 60, "the plant did not start")
            deadline = time.monotonic() + 10.0
            while not (stop.service_is_ready() and release.service_is_ready()):
                assert time.monotonic() < deadline, "the plant's services did not come up"
                ex.spin_once(timeout_sec=0.05)
            clock.wait_until(3.0)  # (sim time) 1.6 m/s: more than 1 s to stop
            r = _call(node, ex, stop)
            assert r.success, r.message
            r = _call(node, ex, release)  # at once: still stopping, refused
            assert not r.success and "still stopping" in r.message
            _until(lambda: "parking brake holding" in sil.log("plant"), 10, "no brake")
            r = _call(node, ex, release)
            assert r.success, r.message
        finally:
            clock.close()
        codes = _end(sil)
        d = _drive(sil)
        log = sil.log("plant")
    assert codes["plant"] == 0, log[-3000:]
    assert d["state"] == "running" and "operator stop" in log
