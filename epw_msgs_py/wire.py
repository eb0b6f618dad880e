"""Deterministic CDR bytes of the SIL's messages, and fast decoding of them.

The nodes publish serialized bytes (``Publisher.publish(bytes)``) and subscribe with
``raw=True``: building, serializing and deserializing message objects costs 10-60 µs per
message in rclpy, these codecs about 1 µs.  They also make payloads reproducible:
rclpy's serializer leaves CDR padding bytes uninitialized (they change from process to
process), these write zeros, so a lockstep run gives bit-identical bags run after run.

The *content* mirrors :mod:`epw_sil.step_msgs` exactly (same fields, frames, order of
operations on the floats); ``tests/test_nodes_wire.py`` checks every encoder against it
field by field and byte by byte outside the padding.

Decoders take any valid CDR of the type: bytes in the layout these encoders write are
unpacked directly; anything else (another frame id, joint order, a message serialized by
rclpy with random padding) goes through rclpy and :mod:`epw_msgs_py.convert`, which
validate it.  Every decoder raises :class:`~epw_msgs_py.errors.ContractError` (a ValueError)
naming the field and the rule for a message that breaks the contract (NaN, wrong joints...).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from typing import Any

from rclpy.serialization import deserialize_message

from epw_msgs_py import contract as c
from epw_msgs_py import convert as cv
from epw_msgs_py.errors import ContractError

NS = 1_000_000_000
ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR little endian, no options
Pair = tuple[float, float]
Ref = tuple[Pair, Pair, Pair]

# Auxiliary topics of the contract (timing counters, recorder flow control).
PLANT_STATS = c.PLANT_STATS
PLANT_STATS_NAMES = c.PLANT_STATS_NAMES
PLANT_STATS_SPEC = c.AUXILIARY_TOPICS[c.PLANT_STATS]
RECORDER_PROGRESS = c.RECORDER_PROGRESS
RECORDER_PROGRESS_EVERY = 20  # samples between two progress messages of a recorder
RECORDER_PROGRESS_SPEC = c.AUXILIARY_TOPICS[c.RECORDER_PROGRESS]


def stamp_ns_of(data: bytes) -> int:
    """Header stamp (ns) of CDR bytes of any stamped type or a rosgraph_msgs/Clock: the
    builtin_interfaces/Time is the first field after the 4-byte encapsulation header."""
    sec, nsec = _STAMP.unpack_from(data, 4)
    return sec * NS + nsec


_STAMP = struct.Struct("<iI")


# --- layouts -----------------------------------------------------------------------------
class _Builder:
    """Writes one message shape: constant bytes (zero padding) and value slots."""

    def __init__(self) -> None:
        self.buf = bytearray(ENCAPSULATION)
        # ("c", bytes) constants, ("v", struct code) values
        self.parts: list[tuple[str, Any]] = [("c", ENCAPSULATION)]

    def _put(self, data: bytes) -> None:
        self.buf += data
        if self.parts and self.parts[-1][0] == "c":
            self.parts[-1] = ("c", self.parts[-1][1] + data)
        else:
            self.parts.append(("c", bytes(data)))

    def _align(self, n: int) -> None:
        pad = -(len(self.buf) - 4) % n
        if pad:
            self._put(bytes(pad))

    def value(self, code: str) -> _Builder:
        size = struct.calcsize("<" + code)
        self._align(size)
        self.buf += bytes(size)
        self.parts.append(("v", code))
        return self

    def u32(self, n: int) -> _Builder:
        self._align(4)
        self._put(struct.pack("<I", n))
        return self

    def string(self, s: str) -> _Builder:
        data = s.encode() + b"\0"
        self.u32(len(data))
        self._put(data)
        return self

    def header(self, frame: str) -> _Builder:
        return self.value("i").value("I").string(frame)

    def strings(self, names: Sequence[str]) -> _Builder:
        self.u32(len(names))
        for n in names:
            self.string(n)
        return self

    def doubles(self, n: int) -> _Builder:
        self.u32(n)
        for _ in range(n):
            self.value("d")
        return self

    def zeros(self, n: int) -> _Builder:
        """``n`` doubles that are always 0.0 (covariances)."""
        self._align(8)
        self._put(bytes(8 * n))
        return self

    def build(self) -> Layout:
        return Layout(self.parts, len(self.buf))


class Layout:
    """One message shape as a single :class:`struct.Struct` (constants as ``Ns`` fields)."""

    def __init__(self, parts: list[tuple[str, Any]], size: int) -> None:
        fmt = "<"
        args: list[Any] = []
        self.value_index: list[int] = []
        self.const_index: list[tuple[int, bytes]] = []
        for kind, x in parts:
            if kind == "c":
                fmt += f"{len(x)}s"
                self.const_index.append((len(args), x))
                args.append(x)
            else:
                fmt += x
                self.value_index.append(len(args))
                args.append(0)
        self.struct = struct.Struct(fmt)
        assert self.struct.size == size
        self.size = size
        self.n = len(self.value_index)

        # pack(v0, v1, ...) = struct.pack(c0, v0, v1, c1, ...): one C call, constants bound
        names = [f"v{i}" for i in range(self.n)]
        call = ", ".join(
            f"c{i}" if i not in self.value_index else names[self.value_index.index(i)]
            for i in range(len(args))
        )
        env = {f"c{i}": x for i, x in self.const_index} | {"_pack": self.struct.pack}
        self.pack = eval(f"lambda {', '.join(names)}: _pack({call})", env)  # noqa: S307
        """The bytes with the slot values in order (positional arguments)."""

    def unpack(self, data: bytes) -> list[Any] | None:
        """The slot values if ``data`` has exactly this shape, else None."""
        if len(data) != self.size:
            return None
        t = self.struct.unpack(data)
        for i, const in self.const_index:
            if t[i] != const:
                return None
        return [t[i] for i in self.value_index]


def _joint_state(names: Sequence[str]) -> Layout:
    return _Builder().header("").strings(names).doubles(2).doubles(2).doubles(2).build()


def _vector3_stamped(frame: str) -> Layout:
    return _Builder().header(frame).value("d").value("d").value("d").build()


def _trajectory(dt_ns: int) -> Layout:
    b = _Builder().header("").strings(c.WHEEL_JOINTS).u32(2)
    for sec, nsec in ((0, 0), divmod(dt_ns, NS)):
        b.doubles(2).doubles(2).doubles(2).u32(0)  # positions, velocities, accelerations, effort
        b.u32(sec).u32(nsec)  # time_from_start
    return b.build()


def _odometry() -> Layout:
    b = _Builder().header(c.ODOM_FRAME).string(c.BASE_FRAME)
    b.value("d").value("d").zeros(1)  # position x, y, z = 0
    b.zeros(2).value("d").value("d")  # orientation x = y = 0, z, w
    b.zeros(36)  # pose covariance
    b.value("d").zeros(2)  # linear x, y = z = 0
    b.zeros(2).value("d")  # angular x = y = 0, z
    b.zeros(36)  # twist covariance
    return b.build()


_CLOCK = _Builder().value("i").value("I").build()
_WHEELS = _joint_state(c.WHEEL_JOINTS)
_MOTORS = _joint_state(c.MOTOR_JOINTS)
_V3_RIGHT = _vector3_stamped(c.RIGHT_MOTOR)
_V3_LEFT = _vector3_stamped(c.LEFT_MOTOR)
_V3 = _vector3_stamped("")
_ODOM = _odometry()
_STATS = _Builder().header("").strings(PLANT_STATS_NAMES).doubles(4).u32(0).u32(0).build()
_F64 = _Builder().value("d").build()
_TWIST = _Builder().header(c.BASE_FRAME).value("d").zeros(2).zeros(2).value("d").build()
_trajectories: dict[int, Layout] = {}


def _traj_layout(dt_ns: int) -> Layout:
    lay = _trajectories.get(dt_ns)
    if lay is None:
        lay = _trajectories[dt_ns] = _trajectory(dt_ns)
    return lay


# --- encoders (content as epw_sil.step_msgs) -----------------------------------------
def clock(stamp_ns: int) -> bytes:
    """rosgraph_msgs/Clock."""
    sec, nsec = divmod(stamp_ns, NS)
    return _CLOCK.pack(sec, nsec)


PLANT_PAYLOAD_TOPICS = (
    c.CLOCK, c.WHEEL_STATES, c.MOTOR_STATES, c.RIGHT_MOTOR_CURRENT, c.LEFT_MOTOR_CURRENT,
    c.ODOM, c.GRADE,
)
"""The topics of :func:`plant_payloads`, in its order."""
VOLTAGE_PAYLOAD_TOPICS = (c.RIGHT_MOTOR_VOLTAGE, c.LEFT_MOTOR_VOLTAGE)
COMMAND_PAYLOAD_TOPICS = (c.RIGHT_MOTOR_CMD_VOLTAGE, c.LEFT_MOTOR_CMD_VOLTAGE, c.SLIDING_SURFACE)
REFERENCE_PAYLOAD_TOPICS = (c.WHEEL_REFERENCE, c.STEERING_STATE)


def plant_payloads(out: Any, stamp_ns: int) -> tuple[bytes, ...]:
    """``step_msgs.plant_messages`` as bytes: (clock, wheel_states, motor_states,
    right current, left current, odom, grade)."""
    sec, nsec = divmod(stamp_ns, NS)
    wa, ws, wt = out.wheel_angle, out.wheel_speed, out.wheel_torque
    ra, rs, cem = out.rotor_angle, out.rotor_speed, out.cem
    i_d, i_q = out.i_d, out.i_q
    px, py, yaw = out.pose
    half = 0.5 * yaw
    grade = out.grade
    return (
        _CLOCK.pack(sec, nsec),
        _WHEELS.pack(sec, nsec, wa[0], wa[1], ws[0], ws[1], wt[0], wt[1]),
        _MOTORS.pack(sec, nsec, ra[0], ra[1], rs[0], rs[1], cem[0], cem[1]),
        _V3_RIGHT.pack(sec, nsec, i_d[0], i_q[0], 0.0),
        _V3_LEFT.pack(sec, nsec, i_d[1], i_q[1], 0.0),
        _ODOM.pack(sec, nsec, px, py, math.sin(half), math.cos(half), out.speed, out.yaw_rate),
        _V3.pack(sec, nsec, grade, math.atan(grade), 0.0),
    )


def voltage_payloads(applied: Any, stamp_ns: int) -> tuple[bytes, bytes]:
    """``step_msgs.voltage_messages`` as bytes: (right, left) applied voltage."""
    sec, nsec = divmod(stamp_ns, NS)
    vd, vq, mag = applied.v_d, applied.v_q, applied.magnitude
    return (
        _V3_RIGHT.pack(sec, nsec, vd[0], vq[0], mag[0]),
        _V3_LEFT.pack(sec, nsec, vd[1], vq[1], mag[1]),
    )


def command_payloads(cmd: Any, stamp_ns: int, tags: tuple[float, float] = (0.0, 0.0)
                     ) -> tuple[bytes, bytes, bytes]:
    """``step_msgs.command_messages`` as bytes: (right cmd, left cmd, sliding surface); the
    commands carry ``tags`` in ``vector.z`` (:mod:`epw_msgs_py.auth`)."""
    sec, nsec = divmod(stamp_ns, NS)
    vd, vq, sg = cmd.v_d, cmd.v_q, cmd.sigma
    return (
        _V3_RIGHT.pack(sec, nsec, vd[0], vq[0], tags[0]),
        _V3_LEFT.pack(sec, nsec, vd[1], vq[1], tags[1]),
        _V3.pack(sec, nsec, sg[0], sg[1], 0.0),
    )


def reference_payloads(
    ref0: Ref, ref1: Ref, stamp_ns: int, dt_ns: int, delta_cmd: float, delta: float,
    delta_rate: float,
) -> tuple[bytes, bytes]:
    """``step_msgs.reference_messages`` as bytes: (wheel_reference, steering_state)."""
    sec, nsec = divmod(stamp_ns, NS)
    (p0, v0, a0), (p1, v1, a1) = ref0, ref1
    return (
        _traj_layout(dt_ns).pack(
            sec, nsec, p0[0], p0[1], v0[0], v0[1], a0[0], a0[1],
            p1[0], p1[1], v1[0], v1[1], a1[0], a1[1],
        ),
        _V3.pack(sec, nsec, delta_cmd, delta, delta_rate),
    )


def vector3_stamped(stamp_ns: int, x: float, y: float, z: float = 0.0) -> bytes:
    """geometry_msgs/Vector3Stamped with an empty frame id."""
    sec, nsec = divmod(stamp_ns, NS)
    return _V3.pack(sec, nsec, x, y, z)


def plant_stats(stamp_ns: int, late: int, missed: int, overruns: int, steps: int) -> bytes:
    """``/epw/plant/stats`` (JointState, names :data:`PLANT_STATS_NAMES`, position = counts)."""
    sec, nsec = divmod(stamp_ns, NS)
    return _STATS.pack(sec, nsec, float(late), float(missed), float(overruns), float(steps))


def float64(value: float) -> bytes:
    """std_msgs/Float64."""
    return _F64.pack(value)


def twist_stamped(stamp_ns: int, v: float, yaw_rate: float) -> bytes:
    """geometry_msgs/TwistStamped in base_link (linear.x, angular.z)."""
    sec, nsec = divmod(stamp_ns, NS)
    return _TWIST.pack(sec, nsec, v, yaw_rate)


# --- decoders ----------------------------------------------------------------------------
def _finite(vals: Sequence[float], field: str) -> None:
    s = sum(vals)
    if s - s != 0.0:
        for v in vals:
            if v - v != 0.0:
                raise ContractError(field, v, "must be finite (no NaN or inf)")
        raise ContractError(field, list(vals), "values too large (sum overflows)")


def _slow(data: bytes, cls: type) -> Any:
    try:
        return deserialize_message(data, cls)
    except Exception as err:  # rclpy raises plain exceptions for bad CDR
        raise ContractError("payload", f"{len(data)} bytes", f"not a valid {cls.__name__} "
                            f"({err})") from err


def _check_stamp(sec: int, nsec: int) -> int:
    if sec < 0 or nsec >= NS:
        raise ContractError("header.stamp", (sec, nsec), "must be sec >= 0, nanosec < 1e9")
    return sec * NS + nsec


def decode_clock(data: bytes) -> int:
    """/clock -> simulation time (ns)."""
    v = _CLOCK.unpack(data)
    if v is None:
        return cv.from_clock(_slow(data, c.TOPICS[c.CLOCK].msg_class))
    return _check_stamp(v[0], v[1])


def decode_wheel_states(data: bytes) -> tuple[int, Pair, Pair]:
    """/epw/wheel_states -> (stamp_ns, (α_r, α_l) rad, (ω_r, ω_l) rad/s)."""
    v = _WHEELS.unpack(data)
    if v is None:
        stamp, pos, vel, _ = cv.from_wheel_states(_slow(data, c.TOPICS[c.WHEEL_STATES].msg_class))
        return stamp, pos, vel
    _finite(v[2:], "wheel_states")
    return _check_stamp(v[0], v[1]), (v[2], v[3]), (v[4], v[5])


def decode_vector3_stamped(data: bytes) -> tuple[int, float, float, float]:
    """Any Vector3Stamped -> (stamp_ns, x, y, z), finite."""
    v = _V3_RIGHT.unpack(data) or _V3_LEFT.unpack(data) or _V3.unpack(data)
    if v is None:
        stamp, x, y, z = cv.from_vector3_stamped(
            _slow(data, c.TOPICS[c.RIGHT_MOTOR_CURRENT].msg_class)
        )
        v = [0, 0, x, y, z]
        _finite(v[2:], "vector")
        return stamp, x, y, z
    _finite(v[2:], "vector")
    return _check_stamp(v[0], v[1]), v[2], v[3], v[4]


def command(stamp_ns: int, side: int, v_d: float, v_q: float, tag: float = 0.0) -> bytes:
    """One cmd_voltage of motor ``side`` (0 right, 1 left), as the controller sends it."""
    sec, nsec = divmod(stamp_ns, NS)
    return (_V3_RIGHT if side == 0 else _V3_LEFT).pack(sec, nsec, v_d, v_q, tag)


def decode_command(data: bytes, side: int) -> tuple[int, float, float, float]:
    """A cmd_voltage of motor ``side`` (0 right, 1 left) -> (stamp_ns, v_d, v_q, tag).  The
    frame id must be that motor's; the values are *not* checked for finiteness (a NaN from the
    commander is a controller fault for the drive to act on, not a message to drop)."""
    frame = c.MOTOR_JOINTS[side]
    v = (_V3_RIGHT if side == 0 else _V3_LEFT).unpack(data)
    if v is None:
        msg = _slow(data, c.TOPICS[c.RIGHT_MOTOR_CMD_VOLTAGE].msg_class)
        if msg.header.frame_id != frame:
            raise ContractError("header.frame_id", msg.header.frame_id, f"must be {frame!r}")
        st, vec = msg.header.stamp, msg.vector
        v = [st.sec, st.nanosec, vec.x, vec.y, vec.z]
    return _check_stamp(v[0], v[1]), v[2], v[3], v[4]


def decode_wheel_reference(data: bytes, dt_ns: int) -> tuple[int, int, Ref, Ref]:
    """/epw/wheel_reference -> (stamp_ns, dt_ns, ref0, ref1) in rad, rad/s, rad/s²."""
    v = _traj_layout(dt_ns).unpack(data)
    if v is None:
        stamp, dt, p0, v0, a0, p1, v1, a1 = cv.from_wheel_reference(
            _slow(data, c.TOPICS[c.WHEEL_REFERENCE].msg_class)
        )
        return stamp, dt, (p0, v0, a0), (p1, v1, a1)
    _finite(v[2:], "points")
    return (
        _check_stamp(v[0], v[1]), dt_ns,
        ((v[2], v[3]), (v[4], v[5]), (v[6], v[7])),
        ((v[8], v[9]), (v[10], v[11]), (v[12], v[13])),
    )


def decode_float64(data: bytes, field: str = "data") -> float:
    """std_msgs/Float64 -> its finite value."""
    v = _F64.unpack(data)
    if v is None:
        return cv.from_float64(_slow(data, c.TOPICS[c.STEERING_ANGLE].msg_class), field)
    if v[0] - v[0] != 0.0:
        raise ContractError(field, v[0], "must be finite (no NaN or inf)")
    return v[0]


def decode_twist_stamped(data: bytes) -> tuple[int, float, float]:
    """/epw/cmd_vel -> (stamp_ns, v m/s, yaw rate rad/s)."""
    v = _TWIST.unpack(data)
    if v is None:
        return cv.from_twist_stamped(_slow(data, c.TOPICS[c.CMD_VEL].msg_class))
    _finite(v[2:], "twist")
    return _check_stamp(v[0], v[1]), v[2], v[3]
