"""The dashboard's frame: the newest values of a run as one JSON-able dict, built at each
30 Hz tick from the payloads the callbacks stored (:mod:`.decimate`), never per sample.

Values and units (``null`` until a topic was seen):

- ``t``: simulated time (s, the newest ``/clock``); ``rtf``: real-time factor;
- ``ws_t``: stamp of the wheel states shown (s): the newest with a reference of its stamp;
  ``pos``, ``vel``: wheel angle (rad) and speed (rad/s), right then left; ``ref_pos``,
  ``ref_vel``: the reference *at that stamp* (the reference node publishes ``lead`` samples
  ahead, so the newest reference is later; null when none of the recent ones matches);
  ``ref_ahead``: the newest reference's right and left speed (rad/s, what a steering command
  changes first); ``err_mm``: tracking error S_ref - S = R (α_ref - α) (mm);
- ``vd``, ``vq``: applied voltages (V); ``id``, ``iq``: currents (A);
- ``pose``: x, y (m), yaw (rad) from ``/epw/odom``; ``v``: its linear speed (m/s);
- ``delta``: steering taken and shaped (rad, > 0 turns left); ``grade``: tan ψ;
- ``drive``: the plant's ``drive_state``, ``brake``, level and message from ``/diagnostics``;
  ``nodes``: level per node; ``stats``: the plant's late / missed counters.

The wheel radius R (m) converts angles to travel; if the bridge is not given it, it is
measured from the data: the plant's odometry speed is v = R (ω_r + ω_l) / 2 for the wheel
speeds of the same stamp.  A payload that does not decode is counted in ``errors``, never raised.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from epw_core.errors import EpwError
from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_msgs_py.codec import NS
from epw_msgs_py.convert import deserialize

PLANT_STATUS = "epw_plant"
LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
MIN_WHEEL_SUM = 1.0  # rad/s: |ω_r + ω_l| below this is too slow to measure R from


def _pair(a: float, b: float) -> list[float]:
    return [a, b]


class FrameBuilder:
    """Keeps the newest decoded values; :meth:`update` takes one tick's payloads."""

    def __init__(self, wheel_radius: float | None = None) -> None:
        self.radius = wheel_radius
        self.radius_source = "given" if wheel_radius is not None else None
        self.values: dict[str, Any] = {
            "t": None, "rtf": None, "ws_t": None, "pos": None, "vel": None, "ref_pos": None,
            "ref_vel": None, "ref_ahead": None, "err_mm": None, "vd": None, "vq": None,
            "id": None, "iq": None, "pose": None, "v": None, "delta": None, "grade": None,
            "drive": None, "nodes": {}, "stats": None, "radius_m": wheel_radius,
        }
        self.errors: dict[str, int] = {}
        self._odom: tuple[int, float] | None = None  # (stamp, v) of the newest odometry
        self._wheels: tuple[int, float] | None = None  # (stamp, ω_r + ω_l) of the newest

    # --- one tick ----------------------------------------------------------------------------
    def update(self, changed: Mapping[str, bytes], references: Iterable[bytes],
               diagnostics: Iterable[bytes], states: Iterable[bytes] = ()) -> dict[str, Any]:
        """Decode ``changed`` (topic -> newest payload) and ``diagnostics`` (oldest first);
        show the newest of the recent wheel ``states`` whose reference is among the recent
        ``references`` (both newest last), so angle, reference and error are of one sample
        (best-effort delivery may drop either); the frame (a fresh dict)."""
        v = self.values
        refs = list(references)
        newest_ws = changed.get(c.WHEEL_STATES)
        ws, ref = self._paired(list(states), refs)
        changed = dict(changed)
        if ws is not None:
            changed[c.WHEEL_STATES] = ws
        for topic, data in changed.items():
            try:
                self._take(topic, data)
            except (EpwError, ValueError, IndexError, TypeError) as err:
                self._count(topic, err)
        if newest_ws is not None and newest_ws is not ws:
            try:  # the radius wants the odometry's stamp: the newest wheel states
                stamp, _, vel = codec.decode_wheel_states(newest_ws)
                self._wheels = (stamp, vel[0] + vel[1])
            except (EpwError, ValueError):
                pass
        self._measure_radius()
        if refs:
            self._reference(refs[-1], ref)
        for data in diagnostics:
            try:
                self._diagnostics(data)
            except Exception as err:  # rclpy raises plain exceptions for bad CDR
                self._count(c.DIAGNOSTICS, err)
        out = dict(v)
        out["nodes"] = dict(v["nodes"])
        out["errors"] = dict(self.errors)
        return out

    @staticmethod
    def _paired(states: list[bytes], refs: list[bytes]) -> tuple[bytes | None, bytes | None]:
        """The newest wheel states with a reference of the same stamp, and that reference."""
        by_stamp: dict[int, bytes] = {}
        for d in refs:
            try:
                by_stamp[codec.stamp_ns(d)] = d
            except codec.CdrError:
                continue
        for d in reversed(states):
            try:
                ref = by_stamp.get(codec.stamp_ns(d))
            except codec.CdrError:
                continue
            if ref is not None:
                return d, ref
        return None, None

    def _count(self, topic: str, _err: BaseException) -> None:
        self.errors[topic] = self.errors.get(topic, 0) + 1

    def _take(self, topic: str, data: bytes) -> None:
        v = self.values
        if topic == c.CLOCK:
            v["t"] = codec.decode_clock(data) / NS
        elif topic == c.WHEEL_STATES:
            stamp, pos, vel = codec.decode_wheel_states(data)
            v["ws_t"], v["pos"], v["vel"] = stamp / NS, _pair(*pos), _pair(*vel)
            self._wheels = (stamp, vel[0] + vel[1])
        elif topic in (c.RIGHT_MOTOR_VOLTAGE, c.LEFT_MOTOR_VOLTAGE):
            side = 0 if topic == c.RIGHT_MOTOR_VOLTAGE else 1
            _, vd, vq, _ = codec.decode_vector3_stamped(data)
            self._set_side("vd", side, vd)
            self._set_side("vq", side, vq)
        elif topic in (c.RIGHT_MOTOR_CURRENT, c.LEFT_MOTOR_CURRENT):
            side = 0 if topic == c.RIGHT_MOTOR_CURRENT else 1
            _, i_d, i_q, _ = codec.decode_vector3_stamped(data)
            self._set_side("id", side, i_d)
            self._set_side("iq", side, i_q)
        elif topic == c.ODOM:
            stamp, x, y, yaw, speed, _ = codec.read_odometry(data)
            v["pose"], v["v"] = [x, y, yaw], speed
            self._odom = (stamp, speed)
        elif topic == c.STEERING_STATE:
            _, taken, shaped, _ = codec.decode_vector3_stamped(data)
            v["delta"] = [taken, shaped]
        elif topic == c.GRADE:
            v["grade"] = codec.decode_vector3_stamped(data)[1]
        elif topic == c.PLANT_STATS:
            _, names, stats, _, _ = codec.JointStateDecoder()(data)
            v["stats"] = dict(zip(names, stats))

    def _set_side(self, key: str, side: int, value: float) -> None:
        cur = self.values[key] or [None, None]
        cur = list(cur)
        cur[side] = value
        self.values[key] = cur

    def _measure_radius(self) -> None:
        """R = 2 v / (ω_r + ω_l) once the newest odometry and wheel states share a stamp."""
        if self.radius is not None or self._odom is None or self._wheels is None \
                or self._odom[0] != self._wheels[0]:
            return
        total = self._wheels[1]
        if abs(total) >= MIN_WHEEL_SUM:
            self.radius = 2.0 * self._odom[1] / total
            self.radius_source = "measured"
            self.values["radius_m"] = self.radius

    def _reference(self, newest: bytes, paired: bytes | None) -> None:
        """The newest reference's speeds; the reference of the shown wheel states (None
        where no recent one has the stamp) and the error against it."""
        v = self.values
        try:
            point = codec.JointTrajectoryDecoder()(newest)[2][0]
            v["ref_ahead"] = [point[1][0], point[1][1]]
            if paired is None:
                v["ref_pos"] = v["ref_vel"] = v["err_mm"] = None
                return
            pos, vel = codec.JointTrajectoryDecoder()(paired)[2][0][:2]
        except (EpwError, ValueError, IndexError) as err:
            self._count(c.WHEEL_REFERENCE, err)
            return
        v["ref_pos"], v["ref_vel"] = [pos[0], pos[1]], [vel[0], vel[1]]
        if self.radius is not None and v["pos"] is not None:
            v["err_mm"] = [1e3 * self.radius * (pos[i] - v["pos"][i]) for i in (0, 1)]

    def _diagnostics(self, data: bytes) -> None:
        msg = deserialize(data, c.AUXILIARY_TOPICS[c.DIAGNOSTICS].type_name)
        for st in msg.status:
            raw = st.level
            level = raw[0] if isinstance(raw, (bytes, bytearray)) else int(raw)
            name = st.name or "(unnamed)"
            self.values["nodes"][name] = LEVELS.get(level, str(level))
            if name == PLANT_STATUS:
                kv = {k.key: k.value for k in st.values}
                self.values["drive"] = {
                    "state": kv.get("drive_state"), "brake": kv.get("brake"),
                    "level": LEVELS.get(level, str(level)), "message": st.message}
