"""The hostile floods: garbage and plausible forgeries on every topic the graph takes in."""

from __future__ import annotations

import json
import math
import random
import struct
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_msgs_py.auth import KEY_ENV, CommandAuth, SenderClock
from epw_sil import drill
from epw_sil.faults.outsider import Outsider, _start_with
from epw_sil.faults.probe import (
    HUGE_NS,
    NS,
    PACE_WINDOW,
    TS,
    _bag_stamps,
    _compare_offline,
    _drive,
    _end,
    _final_diagnostics,
    _in_bag,
    _log_rejections,
    _merge_figures,
    _n_of,
    _recorder_meta,
    _scenario,
    _tracebacks,
    _wheels,
)
from epw_sil.launcher import next_domain

# --- 10. hostile flood -----------------------------------------------------------------------
FAMILIES = {
    "commands": (c.DRIVE_COMMAND,),
    "operator": (c.STEERING_ANGLE, c.CMD_VEL),
    "controller_inputs": (c.DRIVE_STATE, c.WHEEL_REFERENCE),  # what the controller takes
    "clock": (c.CLOCK,),
}
assert tuple(FAMILIES) == drill.FLOOD_FAMILIES


def _bad_nsec(data: bytes) -> bytes:
    return data[:8] + struct.pack("<I", 1_500_000_000) + data[12:]


def _garbage(rng: random.Random, fixed: bool = False) -> bytes:
    # (the first bytes are no CDR encapsulation, so no decoder can take it for a message;
    # Fast DDS refuses to send more than a fixed-size type's 12 bytes: at most 12 for those)
    return b"\xff\x7f" + rng.randbytes(rng.randint(0, 10 if fixed else 120))


class Hostile:
    """Makes the hostile messages: kinds per topic, in rotation."""

    def __init__(self, seed: int = 1, forged: bool = False, clock_jumps: bool = True,
                 n: int = 0) -> None:
        self.rng = random.Random(seed)
        self.n = n  # the run's last sample: a /clock on the grid in 0..n Ts is a genuine one
        self.clock_jumps = clock_jumps
        self.i: dict[str, int] = {}
        self.forged = forged
        self.kinds: dict[str, dict[str, int]] = {}
        self.genuine: dict[str, bytes] = {}  # the latest SIL message seen per topic
        self.own_key = CommandAuth(self.rng.randbytes(16).hex())  # (a forger's: not the run's)
        self.stamp = SenderClock()

    def _pick(self, topic: str, kinds: list[str]) -> str:
        i = self.i[topic] = self.i.get(topic, -1) + 1
        kind = kinds[i % len(kinds)]
        per = self.kinds.setdefault(topic, {})
        per[kind] = per.get(kind, 0) + 1
        return kind

    def make(self, topic: str, k: int) -> tuple[bytes, bool]:
        """(payload, excludable): excludable False for a verbatim replay of a SIL message."""
        now = k * TS
        rng = self.rng
        if self.forged:
            return self._forged(topic, k)
        stamps = {"stale": now - 200 * TS, "future": now + 5000 * TS, "negative": -NS,
                  "huge_stamp": HUGE_NS, "off_grid": now + 123}
        common = ["truncated", "garbage", "bad_nsec", *stamps]
        if topic in c.COMMAND_TOPICS:
            kind = self._pick(topic, ["nan", "inf", "huge", "forged_tag", "one_bad_tag",
                                      "old_protocol", "wrong_names", "vector3", "replay",
                                      *common])
            genuine = self.genuine.get(topic)
            if kind == "replay" and genuine is not None:
                return genuine, False
            tags = (float(rng.getrandbits(48)), float(rng.getrandbits(48)))
            base = codec.drive_command(stamps.get(kind, now), (1.0, 1.0), (2.0, 2.0), tags)
            if kind == "one_bad_tag" and genuine is not None:
                # the commander's own message, the left motor's tag forged: refused whole
                st, v_d, v_q, (tag_r, _tag_l) = codec.decode_drive_command(genuine)
                return codec.drive_command(st, v_d, v_q, (tag_r, tags[1])), True
            return {
                "nan": codec.drive_command(now, (math.nan, 0.0), (0.0, math.nan), tags),
                "inf": codec.drive_command(now, (math.inf, 0.0), (-math.inf, 0.0), tags),
                "huge": codec.drive_command(now, (0.0, 0.0), (1e9, 1e9), tags),
                "old_protocol": self._joint_state(now, list(c.MOTOR_JOINTS), "epw_drive/1",
                                                  (0.0, 1e9, 0.0, 1e9, *tags)),
                "wrong_names": self._joint_state(now, ["left_motor", "front_motor"],
                                                 c.PROTOCOL, (0.0, 1e9, 0.0, 1e9, *tags)),
                "vector3": codec.vector3_stamped(now, 0.0, 1e9),  # (epw_drive/1's shape)
                "truncated": base[:17], "garbage": _garbage(rng), "bad_nsec": _bad_nsec(base),
            }.get(kind, base), True
        if topic == c.STEERING_ANGLE:
            kind = self._pick(topic, ["nan", "inf", "-inf", "huge", "out_of_range",
                                      "truncated", "garbage", "float64"])
            t = self.stamp()
            return {"nan": codec.steering(t, math.nan), "inf": codec.steering(t, math.inf),
                    "-inf": codec.steering(t, -math.inf), "huge": codec.steering(t, 1e308),
                    "out_of_range": codec.steering(t, 9.0),
                    "truncated": codec.steering(t, 0.1)[:30], "garbage": _garbage(rng),
                    "float64": codec.float64(0.1)}[kind], True  # (another type's bytes)
        if topic == c.CMD_VEL:
            kind = self._pick(topic, ["nan", "inf", "huge", *common])
            base = codec.twist_stamped(stamps.get(kind, now), 0.5, 0.1)
            return {"nan": codec.twist_stamped(now, math.nan, 0.0),
                    "inf": codec.twist_stamped(now, 0.0, math.inf),
                    "huge": codec.twist_stamped(now, 1e9, 1e9), "truncated": base[:15],
                    "garbage": _garbage(rng), "bad_nsec": _bad_nsec(base)}.get(kind, base), True
        if topic == c.CLOCK:
            kind = self._pick(topic, common if self.clock_jumps else [
                k for k in common if k not in ("future", "huge_stamp")])
            st = stamps.get(kind, now)
            base = codec.clock(st)
            # a stale or future /clock on the grid within the run has the very bytes of the
            # plant's own for that sample: not told apart (not excludable)
            on_grid = kind in stamps and st % TS == 0 and 0 <= st <= self.n * TS
            # (truncated to 7 bytes: 10 padded to 12 are a valid /clock, on the grid and
            # genuine at every full second)
            return {"truncated": base[:7], "garbage": _garbage(rng, fixed=True),
                    "bad_nsec": _bad_nsec(base)}.get(kind, base), not on_grid
        # controller inputs
        kind = self._pick(topic, ["nan", "inf", "huge", "wrong_names", "old_protocol",
                                  *common])
        st = stamps.get(kind, now)
        val = {"nan": math.nan, "inf": math.inf, "huge": 1e300}.get(kind, 0.5)
        if topic == c.DRIVE_STATE:
            if kind == "wrong_names":  # (the shape of /epw/wheel_states)
                return self._joint_state(now, ["front_wheel", "back_wheel"], c.PROTOCOL,
                                         (0.0,) * 6), True
            if kind == "old_protocol":
                return self._joint_state(now, list(c.STATE_JOINTS), "epw_drive/1",
                                         (0.5,) * 12), True
            base = _plant_like(st, val)[c.DRIVE_STATE]
        else:  # the reference
            if kind in ("wrong_names", "old_protocol"):
                return self._trajectory(now + 20 * TS), True
            r = ((val, val), (val, val), (val, val))
            base = codec.reference_payloads(r, r, st, TS, 0.0, 0.0, 0.0)[0]
        return {"truncated": base[:20], "garbage": _garbage(rng),
                "bad_nsec": _bad_nsec(base)}.get(kind, base), True

    def _forged(self, topic: str, k: int) -> tuple[bytes, bool]:
        """Plausible values stamped a few samples ahead (inside the controller's window),
        untagged or tagged under a key of the forger's own, in turn; operator inputs a hard
        turn (a 0.5 rad steering, a 1 m/s turning cmd_vel) stamped with this host's clock."""
        kind = self._pick(topic, ["untagged", "own_key"])
        auth = self.own_key if kind == "own_key" else None
        if topic == c.STEERING_ANGLE:
            return codec.steering(self.stamp(), 0.5, auth), True
        if topic == c.CMD_VEL:
            return codec.cmd_vel(self.stamp(), 1.0, 0.8, auth), True
        ahead = (k + self.rng.randint(2, 6)) * TS
        if topic == c.CLOCK:  # (the very bytes of a later genuine /clock: not excludable)
            return codec.clock((k + self.rng.randint(3, 8)) * TS), False
        if topic == c.WHEEL_REFERENCE:  # past the trajectory node's lead (25 samples)
            r = ((1.0, 1.0), (2.0, 2.0), (0.0, 0.0))
            return codec.reference_payloads(r, r, (k + 40) * TS, TS, 0.0, 0.0, 0.0,
                                            auth)[0], True
        v = (0.5, 0.5)
        return codec.drive_state(ahead, v, v, v, v, v, auth), True

    def _joint_state(self, stamp: int, names: list[str], frame: str,
                     values: tuple[float, ...]) -> bytes:
        """A JointState: ``values`` = positions, velocities, efforts (one per name each)."""
        from rclpy.serialization import serialize_message
        from sensor_msgs.msg import JointState

        n = len(names)
        m = JointState(name=names, position=list(values[:n]), velocity=list(values[n:2 * n]),
                       effort=list(values[2 * n:3 * n]))
        m.header.frame_id = frame
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp, NS)
        return serialize_message(m)

    def _trajectory(self, stamp: int) -> bytes:
        from rclpy.serialization import serialize_message
        from trajectory_msgs.msg import JointTrajectory

        m = JointTrajectory(joint_names=["front_wheel", "back_wheel"])
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp, NS)
        return serialize_message(m)


def _plant_like(stamp: int, v: float) -> dict[str, bytes]:
    p2 = (v, v)
    out = SimpleNamespace(wheel_angle=p2, wheel_speed=p2, wheel_torque=p2, rotor_angle=p2,
                          rotor_speed=p2, cem=p2, i_d=p2, i_q=p2, pose=(0.0, 0.0, 0.0),
                          speed=0.0, yaw_rate=0.0, grade=0.0)
    return dict(zip(codec.PLANT_PAYLOAD_TOPICS, codec.plant_payloads(out, stamp)))


def _flood(d: Path, quick: bool, forged: bool, clock_jumps: bool = True,
           recorder: str = "parts") -> dict[str, Any]:
    """``recorder="parts"`` (the SIL's default): the bag holds the hostile commands and
    operator inputs the nodes received (their input logs) and none of the rest;
    ``"node"``: the recorder process takes everything and counts its anomalies."""
    # (recorder "node": the recorder's window paces the plant, not the flooder, and the
    # plant ran at about 530 steps/s under the flood here: a longer run for the same count,
    # 20 s: a flooder starved on a loaded machine still sends its count, 2 a sample)
    duration = 3.0 if forged else 5.0 if recorder == "parts" else 20.0
    scn = _scenario(d, f"duration: {duration}\n")
    n = _n_of(scn)
    goal = 500 if forged else 10_500
    families = {f: FAMILIES[f] for f in ("operator", "controller_inputs", "clock")} \
        if forged else FAMILIES
    fig: dict[str, Any] = {"n": n, "per_family_goal": 500 if forged else 10_000,
                           "families": list(families), "recorder": recorder,
                           "forged": forged}
    domain = next_domain()
    out = Outsider(domain, "hostile")
    gen = Hostile(forged=forged, clock_jumps=clock_jumps, n=n)
    exclude: dict[str, set[bytes]] = {}
    sent = dict.fromkeys(families, 0)
    sent_topic: dict[str, int] = {}
    rec_k = [-1]
    progress_sent = {"forged": 0, "replayed": 0}
    unsent: dict[str, int] = {}
    unsent_why: dict[str, str] = {}
    k_lo, k_hi = 100, n - 250
    try:
        out.follow()
        if recorder == "node":  # (parts: the outside node publishes the progress itself)
            out.subscribe(c.topic(c.RECORDER_PROGRESS), lambda data: rec_k.__setitem__(
                0, max(rec_k[0], codec.decode_progress(data) // TS)))
        for t in c.COMMAND_TOPICS:
            out.subscribe(c.TOPICS[t], lambda data, t=t: None if data in exclude.get(t, ())
                          else gen.genuine.__setitem__(t, data))
        # pacing: in lockstep the plant runs as fast as its loop closes, faster than this
        # Python flooder sends (about 4,000 messages/s): the recorder process' window paces
        # it (recorder "node"); without one (parts) the outside node takes the recorder's
        # part in the plant's back-pressure (recorder_window), its progress the sample whose
        # quota it has sent
        pace = None
        if recorder == "parts":
            spec = c.topic(c.RECORDER_PROGRESS)
            pace = out.node.create_publisher(spec.msg_class, spec.name, spec.qos)
        sil, pubs = _start_with(d, scn, out, domain, [t for ts in families.values() for t in ts],
                                recorder=recorder, pace=PACE_WINDOW if pace else 0)
        # the pacing is the recorder's part: signed with the run's key like its progress;
        # forged runs also send forged progress (far ahead: it would let the plant outrun the
        # pacing) and replay the first genuine one
        run_auth = CommandAuth(sil.env[KEY_ENV])
        paced = [-1]
        first_pace: list[bytes] = []

        def pace_to(k: int) -> None:
            if pace is None or k <= paced[0]:
                return
            paced[0] = k
            data = codec.progress(k * TS, run_auth)
            pace.publish(data)
            first_pace[:] = first_pace or [data]
            if forged and k >= k_lo and progress_sent["forged"] < goal:
                for auth in (None, gen.own_key):
                    pace.publish(codec.progress((k + 10_000) * TS, auth))
                    progress_sent["forged"] += 1
                pace.publish(first_pace[0])
                progress_sent["replayed"] += 1
        with sil:
            plant = sil.procs["plant"]
            deadline = time.monotonic() + 300
            t_first = t_last = None
            while plant.poll() is None and time.monotonic() < deadline:
                out.spin(0.0005)
                k = out.k()
                # (past k_hi: what is still short of the goal, a loaded flooder's arrears)
                if k < k_lo or recorder == "node" and k - rec_k[0] > 150:
                    if k >= 0:
                        pace_to(k)
                    continue
                quota = math.ceil(goal * min(1.0, (k - k_lo + 1) / (k_hi - k_lo + 1)))
                for fam, topics in families.items():
                    burst = 0
                    while sent[fam] < quota and burst < 32:
                        t = topics[sent[fam] % len(topics)]
                        data, excl = gen.make(t, k)
                        try:
                            pubs[t].publish(data)
                        except Exception as err:  # noqa: BLE001 (the middleware refused it)
                            unsent[t] = unsent.get(t, 0) + 1
                            unsent_why.setdefault(t, str(err)[:120])
                            continue
                        if t == c.DRIVE_STATE:  # (the topic it follows the run by)
                            out.sent(data)
                        if excl:  # (DDS pads a payload to a multiple of 4 bytes)
                            exclude.setdefault(t, set()).update(
                                (data, data + b"\0" * (-len(data) % 4)))
                        sent[fam] += 1
                        sent_topic[t] = sent_topic.get(t, 0) + 1
                        burst += 1
                        t_last = time.monotonic()
                        t_first = t_first or t_last
                if all(sent[f] >= quota for f in families):
                    pace_to(k)  # sample k's quota is out
            fig["exit"] = _end(sil)
            fig["drive"] = _drive(sil)
            fig["merge"] = _merge_figures(sil)
            fig["logs_traceback"] = _tracebacks(sil)
            logs_text = {nm: sil.log(nm) for nm in ("plant", "trajectory", "controller")}
            timing = json.loads(sil.timing_file.read_text()) if sil.timing_file.exists() else {}
    finally:
        out.close()
    fig["sent_by_family"] = sent
    if forged and recorder == "parts":
        fig["progress_sent"] = progress_sent
    fig["sent_by_topic"] = sent_topic
    fig["refused_by_the_middleware"] = {"count": unsent, "error": unsent_why}
    fig["kinds_by_topic"] = gen.kinds
    span = (t_last - t_first) if t_first and t_last else 0.0
    fig["flood_wall_s"] = span
    fig["paced_by"] = "the outside node (recorder_window)" if recorder == "parts" else \
        "the recorder process"
    fig["rate_per_s"] = sum(sent.values()) / span if span > 0 else None
    fig["sil_steps_per_s"] = timing.get("steps_per_s")
    fig["logged_rejections"] = {nm: _log_rejections(t) for nm, t in logs_text.items()}
    bag = d / "bag"
    fig["diagnostics_final"] = {
        nm: {k: v for k, v in vals.items() if k.startswith("refused_") or k in (
            "message", "anomalies", "callback_errors")}
        for nm, vals in _final_diagnostics(bag).items()}
    # the hostile messages in the bag, per family (parts: only the logged inputs can be)
    hostile = _in_bag(bag, {t: exclude.get(t, set()) for ts in families.values() for t in ts})
    fig["hostile_in_bag"] = {fam: sum(len(hostile[t]) for t in ts)
                             for fam, ts in families.items()}
    meta = _recorder_meta(bag)
    fig["recorder_anomalies"] = int(meta.get("anomalies", "0"))
    fig["recorder_callback_errors"] = int(meta.get("callback_errors", "0"))
    by_topic = json.loads(meta.get("anomalies_by_topic", "{}"))
    fig["recorder_anomalies_by_family"] = {
        fam: sum(sum(by_topic.get(t, {}).values()) for t in ts) for fam, ts in families.items()}
    stamps, ws = _bag_stamps(bag, exclude)
    fig["lost"] = drill.lost_by_topic(stamps, drill.SAMPLE_TOPICS, n, TS)
    wheels, problems = _wheels(ws[c.WHEEL_STATES])
    fig.update(_compare_offline(scn, wheels, problems))
    return fig


def f_hostile_flood(d: Path, quick: bool) -> dict[str, Any]:
    return _flood(d, quick, forged=False)


def f_hostile_flood_recorder(d: Path, quick: bool) -> dict[str, Any]:
    return _flood(d, quick, forged=False, recorder="node")


def f_hostile_flood_no_clock_jumps(d: Path, quick: bool) -> dict[str, Any]:
    return _flood(d, quick, forged=False, clock_jumps=False)


def f_hostile_forged_inputs(d: Path, quick: bool) -> dict[str, Any]:
    return _flood(d, quick, forged=True)
