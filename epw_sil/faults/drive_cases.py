"""The faults of the drive: a controller killed in real time, rogue commands, bad stamps, a
publisher-only outsider, kills in lockstep, a controller restart."""

from __future__ import annotations

import json
import random
import re
import signal
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_sil import drill
from epw_sil.faults.outsider import Outsider, _start_with
from epw_sil.faults.probe import (
    HUGE_NS,
    NS,
    PY,
    TS,
    _bag_stamps,
    _compare_offline,
    _drive,
    _end,
    _final_diagnostics,
    _in_bag,
    _kill,
    _merge_figures,
    _n_of,
    _recorder_meta,
    _scenario,
    _start,
    _tracebacks,
    _until,
    _wheels,
    sil_config,
)
from epw_sil.launcher import SilRun, next_domain, sil_env


# --- 1. real-time controller kill ---------------------------------------------------------
def f_rt_controller_kill(d: Path, quick: bool) -> dict[str, Any]:
    scn = _scenario(d, "{}\n")  # the paper scenario as it is
    n = _n_of(scn)
    fig: dict[str, Any] = {"n": n, "command_timeout": 0.05, "recorder": "parts"}
    with _start(d, scn, realtime=True) as sil:
        _until(lambda: "first step" in sil.log("plant"), 90, "the plant did not start")
        # real time starts at the first step (sample 0's commands in): sample 1 is due then,
        # so simulated time is Ts + the wall time since that log line (rtf 1)
        t_first = drill.first_log_time(sil.log("plant"), "first step")
        if t_first is None:
            raise RuntimeError("no wall time on the plant's 'first step' line")
        time.sleep(max(0.0, t_first + 7.0 - TS / NS - time.time()))
        sil.procs["controller"].send_signal(signal.SIGKILL)
        fig["kill_t"] = time.time() - t_first + TS / NS
        fig["exit"] = _end(sil)
        dr = fig["drive"] = _drive(sil)
        fig["merge"] = _merge_figures(sil)
        fig["logs_traceback"] = _tracebacks(sil)
        m = re.search(r"command timeout ([0-9.eE+-]+) s", sil.log("plant"))
        if m:
            fig["command_timeout"] = float(m.group(1))
    fig["max_gap_before_kill_s"] = dr.get("max_command_gap_s")
    stamps, ws = _bag_stamps(d / "bag")
    wheels, _ = _wheels(ws[c.WHEEL_STATES])
    fig["wheel_states"] = len(wheels)
    fig["lost"] = drill.lost_by_topic(stamps, drill.PLANT_SAMPLE_TOPICS, n, TS)
    cmds = stamps.get(c.DRIVE_COMMAND, [])  # (the commands the plant received)
    fig["last_command_t"] = max(cmds) * 1e-9 if cmds else None
    fig.update(drill.stop_figures(wheels, fig["kill_t"], dr.get("held_t")))
    return fig


# --- 2. rogue 1e9 V -------------------------------------------------------------------------
def _rogue_command(kind: str, k: int, genuine: bytes | None, rng: random.Random) -> bytes:
    """A rogue drive command with 1e9 V for sample k: ``untagged`` (tags 0), ``forged``
    (random 48-bit tags, as the commander's look), ``half_genuine`` (the right half of the
    commander's latest command, tag and all, the left half 1e9 V with a forged tag: the plant
    must refuse the whole message)."""
    if kind == "half_genuine" and genuine is not None:
        stamp, v_d, v_q, tags = codec.decode_drive_command(genuine)
        return codec.drive_command(stamp, (v_d[0], 0.0), (v_q[0], 1e9),
                                   (tags[0], float(rng.getrandbits(48))))
    tags = (0.0, 0.0) if kind == "untagged" else (float(rng.getrandbits(48)),
                                                   float(rng.getrandbits(48)))
    return codec.drive_command(k * TS, (0.0, 0.0), (1e9, 1e9), tags)


def f_rogue_1e9V(d: Path, quick: bool) -> dict[str, Any]:
    scn = _scenario(d, "duration: 2.0\n" if quick else "{}\n")
    n = _n_of(scn)
    fig: dict[str, Any] = {"n": n, "recorder": "parts"}
    domain = next_domain()
    rogue = Outsider(domain, "rogue")
    rng = random.Random(7)
    sent: set[bytes] = set()
    kinds: dict[str, int] = {}
    genuine: list[bytes] = []
    count = 0
    try:
        rogue.follow()
        rogue.subscribe(  # the commander's commands (not the rogue's own)
            c.TOPICS[c.DRIVE_COMMAND],
            lambda data: None if data in sent else genuine.append(data))
        sil, pubs = _start_with(d, scn, rogue, domain, [c.DRIVE_COMMAND])
        pub = pubs[c.DRIVE_COMMAND]
        with sil:
            plant = sil.procs["plant"]
            deadline = time.monotonic() + 180
            next_t = 0.0
            while plant.poll() is None and time.monotonic() < deadline:
                rogue.spin(0.001)
                k = rogue.k()
                if k < 1 or k > n - 100 or time.monotonic() < next_t:
                    continue
                next_t = time.monotonic() + 0.003
                kind = ("untagged", "forged", "half_genuine")[count % 3]
                if kind == "half_genuine" and not genuine:
                    kind = "forged"
                data = _rogue_command(kind, k, genuine[-1] if genuine else None, rng)
                del genuine[:-1]
                pub.publish(data)
                # (DDS pads a payload to a multiple of 4 bytes)
                sent.update((data, data + b"\0" * (-len(data) % 4)))
                kinds[kind] = kinds.get(kind, 0) + 1
                count += 1
            fig["exit"] = _end(sil)
            fig["drive"] = _drive(sil)
            fig["merge"] = _merge_figures(sil)
            fig["logs_traceback"] = _tracebacks(sil)
    finally:
        rogue.close()
    fig["sent"] = count
    fig["kinds"] = kinds
    bag = d / "bag"
    plant_diag = _final_diagnostics(bag).get("epw_plant", {})
    fig["diagnostics_refused"] = int(plant_diag["refused_commands"]) \
        if "refused_commands" in plant_diag else None
    got = _in_bag(bag, {c.DRIVE_COMMAND: sent})[c.DRIVE_COMMAND]
    fig["forged_in_bag"] = len(got)
    # the plant logs a command at its current sample: on the grid, never before the stamp
    # the rogue read off the plant's state
    fig["forged_logged_before_stamp"] = sum(
        1 for lt, data in got if lt % TS or lt < codec.stamp_ns(data))
    stamps, ws = _bag_stamps(bag, {c.DRIVE_COMMAND: sent})
    fig["lost"] = drill.lost_by_topic(stamps, drill.SAMPLE_TOPICS, n, TS)
    wheels, problems = _wheels(ws[c.WHEEL_STATES])
    fig.update(_compare_offline(scn, wheels, problems))
    return fig


# --- 3. negative / huge stamps ---------------------------------------------------------------
def _payloads_at(stamp: int) -> dict[str, bytes]:
    """One plausible message of every stamped contract topic, stamped ``stamp`` (ns)."""
    z2 = (0.0, 0.0)
    out = SimpleNamespace(wheel_angle=z2, wheel_speed=z2, wheel_torque=z2, rotor_angle=z2,
                          rotor_speed=z2, cem=z2, i_d=z2, i_q=z2, pose=(0.0, 0.0, 0.0),
                          speed=0.0, yaw_rate=0.0, grade=0.0)
    p = dict(zip(codec.PLANT_PAYLOAD_TOPICS, codec.plant_payloads(out, stamp)))
    applied = SimpleNamespace(v_d=z2, v_q=z2, magnitude=z2)
    p.update(zip(codec.VOLTAGE_PAYLOAD_TOPICS, codec.voltage_payloads(applied, stamp)))
    cmd = SimpleNamespace(v_d=z2, v_q=z2, sigma=z2)
    p.update(zip(codec.COMMAND_PAYLOAD_TOPICS, codec.command_payloads(cmd, stamp)))
    ref = (z2, z2, z2)
    p.update(zip(codec.REFERENCE_PAYLOAD_TOPICS,
                 codec.reference_payloads(ref, ref, stamp, TS, 0.0, 0.0, 0.0)))
    # (no operator input: their stamps are a front-end's clock, not compared with the
    # recorder's; the steering and cmd_vel are recorded by the reference node either way)
    return p


def _stamp_fault(d: Path, quick: bool, stamp: int) -> dict[str, Any]:
    # about the recorder process (its bag's duration, its anomaly counts): recorder "node",
    # which takes every topic off the graph, the outside node's messages too
    scn = _scenario(d, "duration: 2.0\n")
    n = _n_of(scn)
    fig: dict[str, Any] = {"n": n, "scenario_duration_s": 2.0, "stamp_ns": stamp,
                           "recorder": "node"}
    domain = next_domain()
    out = Outsider(domain, "bad_stamps")
    payloads = _payloads_at(stamp)
    try:
        out.follow()
        sil, pubs = _start_with(d, scn, out, domain, list(payloads), recorder="node")
        with sil:
            deadline = time.monotonic() + 120
            # mid-run if the outside node follows the run that far, else right after the
            # plant's end: the recorder takes messages until it is stopped either way
            while (out.k() < 300 and sil.procs["plant"].poll() is None
                   and time.monotonic() < deadline):
                out.spin(0.002)
            if out.k() < 300 and sil.procs["plant"].poll() is None:
                raise RuntimeError("the outside node saw no sample 300")
            for t, data in payloads.items():
                out.sent(data)
                pubs[t].publish(data)
            fig["sent_at_k"] = out.k()
            # the recorder holds them once it acknowledged them (a lost one is repaired
            # within a heartbeat): the run's end must not come first
            from rclpy.duration import Duration

            fig["acked"] = all(pubs[t].wait_for_all_acked(Duration(seconds=10))
                               for t in payloads)
            while sil.procs["plant"].poll() is None and time.monotonic() < deadline:
                out.spin(0.01)
            fig["exit"] = _end(sil)
            fig["drive"] = dr = _drive(sil)
            fig["fault"] = dr.get("fault")
            fig["logs_traceback"] = _tracebacks(sil)
            rec_log = sil.log("recorder")
    finally:
        out.close()
    fig["sent_topics"] = sorted(payloads)
    fig["recorder_log_anomalies"] = next(
        (ln.split("anomalies: ", 1)[1] for ln in rec_log.splitlines() if "anomalies: " in ln), None)
    from epw_bag.errors import BagError
    from epw_bag.opener import open_bag
    from epw_recorder.node import read_stamp

    bag = d / "bag"
    try:
        with open_bag(bag) as b:
            fig["bag_duration_s"] = b.duration_ns * 1e-9
            fig["recorded_topics"] = sorted({t for t, _lt, data in b.messages()
                                             if read_stamp(data) == stamp})
        fig["bag_finished"] = (bag / "metadata.yaml").is_file()
    except (BagError, OSError) as err:
        fig["bag_finished"] = False
        fig["bag_error"] = str(err)
    if fig["bag_finished"]:
        meta = _recorder_meta(bag)
        fig["anomalies_total"] = int(meta.get("anomalies", "0"))
        fig["anomalies_by_topic"] = json.loads(meta.get("anomalies_by_topic", "{}"))
        stamps, _ = _bag_stamps(bag, {t: {p} for t, p in payloads.items()})
        who = [k for k, v in fig["exit"].items() if v == 0 or k == "plant"]
        fig["lost"] = drill.lost_by_topic(
            stamps, [t for w in who for t in drill.PUBLISHED_BY.get(w, ())], n, TS)
    return fig


def f_negative_stamp(d: Path, quick: bool) -> dict[str, Any]:
    return _stamp_fault(d, quick, -NS)


def f_huge_stamp(d: Path, quick: bool) -> dict[str, Any]:
    return _stamp_fault(d, quick, HUGE_NS)


# --- 4. a publisher-only outsider ------------------------------------------------------------
def _timed_run(d: Path, scn: Path, topics: tuple[str, ...] = ()) -> dict[str, Any]:
    logs = d / "logs"
    domain = next_domain()
    out = Outsider(domain, "publisher_only") if topics else None
    res: dict[str, Any] = {}
    try:
        if out is not None:
            for t in topics:
                out.publisher(t)
            for _ in range(50):
                out.spin(0.01)
        t0 = time.monotonic()
        with SilRun(sil_config(scn, bag=d / "bag"), logs, sil_env(logs, domain),
                    python=PY) as sil:
            plant = sil.procs["plant"]
            t_start = None
            while plant.poll() is None and time.monotonic() < t0 + 180:
                if out is not None:
                    out.spin(0.01)
                else:
                    time.sleep(0.01)
                if t_start is None and "step 0" in sil.log("plant"):
                    t_start = time.monotonic() - t0
            res["exit"] = _end(sil)
            res["wall_s"] = time.monotonic() - t0
            res["start_s"] = t_start
            log = sil.log("plant")
            res["startup_timeout"] = "start-up: still missing" in log
            res["logs_traceback"] = _tracebacks(sil)
    finally:
        if out is not None:
            out.close()
    return res


def _publisher_only(d: Path, topics: tuple[str, ...]) -> dict[str, Any]:
    scn = _scenario(d, "duration: 2.0\n")
    ref = _timed_run(d / "reference", scn)
    fig = _timed_run(d / "with_publisher", scn, topics)
    fig["publishes"] = list(topics)
    fig["reference_wall_s"] = ref["wall_s"]
    fig["reference_exit"] = ref["exit"]
    fig["started"] = fig.get("start_s") is not None
    n = _n_of(scn)
    stamps, _ = _bag_stamps(d / "with_publisher" / "bag")
    fig["lost"] = drill.lost_by_topic(stamps, drill.SAMPLE_TOPICS, n, TS)
    fig["drive"] = json.loads((d / "with_publisher" / "logs" / "plant_timing.json").read_text()
                              )["drive"] if (d / "with_publisher" / "logs" /
                                             "plant_timing.json").exists() else {}
    return fig


def f_publisher_only(d: Path, quick: bool) -> dict[str, Any]:
    return _publisher_only(d, (c.DRIVE_COMMAND,))


def f_publisher_only_wheel_states(d: Path, quick: bool) -> dict[str, Any]:
    # (the name is the old one: /epw/drive/state is now the controller's input, and
    # /epw/wheel_states a view)
    return _publisher_only(d, (c.DRIVE_STATE, c.WHEEL_STATES))


# --- 5. lockstep kills -----------------------------------------------------------------------
def _lockstep_kill(d: Path, who: str) -> dict[str, Any]:
    scn = _scenario(d, "duration: 3.0\n")
    n = _n_of(scn)
    # a killed recorder is not a lockstep peer; until its DDS lease ends (20 s) writing to it
    # slows every publisher, so the peers get the default peer_timeout there
    peer = 5.0 if who == "recorder" else 2.0
    params = {"plant": {"peer_timeout": peer, "recorder_timeout": 2.0}}
    # the recorder kill is about the recorder process: recorder "node" (with "parts" there
    # is none); the others run the default, each node writing its bag part
    recorder = "node" if who == "recorder" else "parts"
    fig: dict[str, Any] = {"n": n, "killed": who, "peer_timeout": peer, "recorder_timeout": 2.0,
                           "recorder": recorder}
    with _start(d, scn, params=params, recorder=recorder) as sil:
        _until(lambda: "first step" in sil.log("plant"), 90, "the plant did not start")
        time.sleep(0.3)
        t_kill = _kill(sil, who)
        fig["exit"] = _end(sil, timeout=120)
        dr = fig["drive"] = _drive(sil)
        fig["merge"] = _merge_figures(sil)
        log = sil.log("plant")
        fig["logs_traceback"] = _tracebacks(sil)
    marker = "recorder stalled" if who == "recorder" else "SAFE STOP"
    t_det = drill.first_log_time(log, marker)
    fig["detect_s"] = None if t_det is None else t_det - t_kill
    fig["stalled_logged"] = "recorder stalled" in log
    fig["done_all"] = f"done: {n + 1} samples" in log
    if who == "controller":
        fig["named_in_log"] = "lockstep: no command for t=" in log and "controller" in log
    elif who == "trajectory":
        fig["named_in_log"] = "reference node lost" in log
    stamps, _ = _bag_stamps(d / "bag", tolerant=who == "recorder")
    if who == "recorder":
        fig["lost"] = drill.lost_by_topic(stamps, drill.SAMPLE_TOPICS, n, TS)
    else:
        # (the controller has no input once the reference node is gone)
        dead = {who, "controller"}
        fig["lost"] = drill.lost_by_topic(stamps, [t for w, ts in drill.PUBLISHED_BY.items()
                                                   if w not in dead for t in ts], n, TS)
        fig["not_produced_after_kill"] = drill.lost_by_topic(
            stamps, [t for w in sorted(dead) for t in drill.PUBLISHED_BY[w]], n, TS)
    fig["unwatched"] = dr.get("unwatched")
    return fig


def f_lockstep_controller_kill(d: Path, quick: bool) -> dict[str, Any]:
    return _lockstep_kill(d, "controller")


def f_lockstep_trajectory_kill(d: Path, quick: bool) -> dict[str, Any]:
    return _lockstep_kill(d, "trajectory")


def f_lockstep_recorder_kill(d: Path, quick: bool) -> dict[str, Any]:
    return _lockstep_kill(d, "recorder")


# --- 6. controller restart -------------------------------------------------------------------
def f_controller_restart(d: Path, quick: bool) -> dict[str, Any]:
    scn = _scenario(d, "duration: 2.0\n")
    n = _n_of(scn)
    fig: dict[str, Any] = {"n": n, "peer_timeout": 5.0, "recorder": "parts"}
    with _start(d, scn) as sil:
        _until(lambda: "first step" in sil.log("plant"), 90, "the plant did not start")
        time.sleep(0.3)
        t = time.monotonic()
        sil.procs["controller"].send_signal(signal.SIGKILL)
        sil.procs["controller"].wait()
        sil.restart("controller")
        fig["restarted_after_s"] = time.monotonic() - t
        fig["exit"] = _end(sil)
        fig["drive"] = _drive(sil)
        fig["merge"] = _merge_figures(sil)
        fig["logs_traceback"] = _tracebacks(sil)
    stamps, ws = _bag_stamps(d / "bag")
    fig["lost"] = drill.lost_by_topic(stamps, drill.SAMPLE_TOPICS, n, TS)
    wheels, problems = _wheels(ws[c.WHEEL_STATES])
    fig.update(_compare_offline(scn, wheels, problems))
    return fig
