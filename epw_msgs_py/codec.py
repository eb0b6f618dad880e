"""The one CDR codec: the contract's messages as bytes, and the exact length of any message.

Classic (XCDR1) CDR as ROS 2 writes it: a 4-byte encapsulation header (``00 01`` little
endian, ``00 00`` big endian), then the payload; every primitive is aligned to its own size
*relative to the payload start* (byte 4); a string is a uint32 length (with the NUL) and its
bytes; a sequence is a uint32 count and its elements; fixed arrays have no count; nested
structs add no alignment of their own.  One :class:`Layout` (a message shape as one
:class:`struct.Struct`) serves

- the **encoders** the nodes and ``scripts/simulate.py`` publish with (``clock``,
  ``plant_payloads`` ...): ~1 µs against 10-60 µs for rclpy's message objects, and zero padding
  where rclpy leaves it uninitialized, so lockstep runs give bit-identical bags; the content is
  :mod:`epw_sil.step_msgs`' (``tests/test_nodes_wire.py``);
- the **contract decoders** (``decode_*``): bytes in the encoders' layout are unpacked at once,
  any other valid CDR goes through rclpy and :mod:`epw_msgs_py.convert`; ContractError;
- the analysis' **readers** (``read_*``, the ``*Decoder`` classes): any frame, names, array
  lengths and byte order, a topic's layout learned from its first message; CdrError.

rclpy's ``serialize_message`` returns a buffer of the *estimated* size (it counts alignment for
empty sequences of 8-byte values): :func:`serialize` cuts the bytes after the message, which
strict readers (rosbags) reject; :func:`message_end` finds where a message ends.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Sequence
from functools import cache
from typing import Any

from rclpy.serialization import deserialize_message, serialize_message
from rosidl_parser import definition as d

from epw_msgs_py import contract as c
from epw_msgs_py import convert as cv
from epw_msgs_py.errors import ContractError, EpwError

NS = 1_000_000_000
ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR little endian, no options
Pair = tuple[float, float]
Ref = tuple[Pair, Pair, Pair]
Point = tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...], tuple[float, ...], int]


class CdrError(EpwError):
    """A buffer that is not plain CDR of the expected layout (too short or wrong kind)."""


def _pad(o: int, n: int) -> int:
    """Padding before an ``n``-byte primitive at buffer offset ``o`` (payload at byte 4)."""
    return -(o - 4) % n


_ST = {k: {f: struct.Struct(order + f) for f in ("I", "iI", "iII", "d", "3d", "6d", "7d")}
       for k, order in ((1, "<"), (0, ">"))}  # by encapsulation byte 1 (1 little endian)
_U32 = {k: st["I"] for k, st in _ST.items()}
_LE_HEADER, _LE_3D = _ST[1]["iII"], _ST[1]["3d"]  # stamp and frame_id length; a vector
_LE_TIME, _BE_TIME = _ST[1]["iI"], _ST[0]["iI"]


def _kind(b: bytes) -> int:
    """Byte order of ``b`` (1 little, 0 big endian), or CdrError if it is not plain CDR."""
    if len(b) < 4:
        raise CdrError(f"CDR buffer of {len(b)} bytes has no encapsulation header")
    if b[0] != 0 or b[1] > 1:
        raise CdrError(f"CDR encapsulation {b[:2].hex()} is not plain CDR (00 00 / 00 01); "
                       "XCDR2 and parameter-list encodings are not supported")
    return b[1]


def stamp_parts(b: bytes) -> tuple[int, int]:
    """(sec, nanosec) of the builtin_interfaces/Time first in the payload (a header stamp, or
    a rosgraph_msgs/Clock)."""
    if len(b) >= 12 and b[0] == 0 and b[1] < 2:
        return (_LE_TIME if b[1] else _BE_TIME).unpack_from(b, 4)
    _kind(b)  # raises for what is not plain CDR
    raise CdrError(f"stamp: truncated CDR buffer of {len(b)} bytes")


def stamp_ns(b: bytes) -> int:
    """Header stamp (ns) of CDR bytes of any stamped type or a rosgraph_msgs/Clock."""
    if len(b) >= 12 and b[0] == 0 and b[1] < 2:
        sec, nsec = (_LE_TIME if b[1] else _BE_TIME).unpack_from(b, 4)
        return sec * NS + nsec
    sec, nsec = stamp_parts(b)  # raises
    return sec * NS + nsec


# --- layouts -----------------------------------------------------------------------------
class _Builder:
    """Lays out one message shape: constant bytes, value slots (``struct`` codes) and padding.

    Padding is zero bytes, or (``skip_padding``, a shape learned from a message) ignored, so
    that later messages match even where rclpy leaves padding random."""

    def __init__(self, big: bool = False, skip_padding: bool = False) -> None:
        self.order = ">" if big else "<"
        self.skip_padding = skip_padding
        self.size = 4
        self.parts: list[tuple[str, Any]] = [("c", b"\x00\x00\x00\x00" if big else ENCAPSULATION)]

    def _put(self, data: bytes) -> None:
        self.size += len(data)
        if self.parts[-1][0] == "c":
            self.parts[-1] = ("c", self.parts[-1][1] + data)
        else:
            self.parts.append(("c", data))

    def _align(self, n: int) -> None:
        pad = _pad(self.size, n)
        if pad and not self.skip_padding:
            self._put(bytes(pad))
        elif pad:
            self.size += pad
            self.parts.append(("x", pad))

    def value(self, *codes: str) -> _Builder:
        for code in codes:
            size = struct.calcsize("<" + code)
            self._align(size)
            self.size += size
            self.parts.append(("v", code))
        return self

    def u32(self, n: int) -> _Builder:
        self._align(4)
        self._put(struct.pack(self.order + "I", n))
        return self

    def string(self, s: str) -> _Builder:
        data = s.encode() + b"\0"
        self.u32(len(data))
        self._put(data)
        return self

    def header(self, frame: str) -> _Builder:
        return self.value("i", "I").string(frame)

    def strings(self, names: Sequence[str]) -> _Builder:
        self.u32(len(names))
        for n in names:
            self.string(n)
        return self

    def doubles(self, n: int) -> _Builder:
        return self.u32(n).value(*"d" * n)

    def zeros(self, n: int) -> _Builder:
        """``n`` doubles that are always 0.0 (covariances)."""
        self._align(8)
        self._put(bytes(8 * n))
        return self

    def build(self) -> Layout:
        return Layout(self.order, self.parts)


class Layout:
    """One message shape as a single :class:`struct.Struct` (constants as ``Ns`` fields).

    ``pack(v0, v1, ...)`` gives the bytes with the slot values in order; ``match(data)`` the
    slot values as a tuple if ``data`` starts with this shape (bytes after it are ignored, as
    rclpy's deserializer ignores them), else None.  Both are generated once, as one C call."""

    def __init__(self, order: str, parts: list[tuple[str, Any]]) -> None:
        fmt, env, slots, consts = order, {}, [], []
        for kind, x in parts:
            if kind == "x":  # padding: no field
                fmt += f"{x}x"
                continue
            i = len(slots) + len(consts)  # the field's index in the unpacked tuple
            if kind == "c":
                fmt += f"{len(x)}s"
                env[f"c{i}"] = x
                consts.append(i)
            else:
                fmt += x
                slots.append(i)
        self.struct = struct.Struct(fmt)
        self.size = self.struct.size
        env |= {"_pack": self.struct.pack, "_unpack_from": self.struct.unpack_from}
        names = [f"v{i}" for i in slots]
        args = ", ".join(f"c{i}" if i in consts else f"v{i}" for i in sorted(consts + slots))
        differs = " or ".join(f"t[{i}] != c{i}" for i in consts)
        values = "".join(f"t[{i}], " for i in slots)
        src = (f"def pack({', '.join(names)}):\n    return _pack({args})\n"
               f"def match(data):\n    if len(data) < {self.size}:\n        return None\n"
               f"    t = _unpack_from(data)\n    if {differs}:\n        return None\n"
               f"    return ({values})\n")
        exec(src, env)  # noqa: S102 (generated from this module's own layouts)
        self.pack: Callable[..., bytes] = env["pack"]
        self.match: Callable[[bytes], tuple[Any, ...] | None] = env["match"]


def _joint_state(names: Sequence[str], frame: str = "") -> Layout:
    n = len(names)
    return _Builder().header(frame).strings(names).doubles(n).doubles(n).doubles(n).build()


def _vector3_stamped(frame: str) -> Layout:
    return _Builder().header(frame).value("d", "d", "d").build()


@cache
def _trajectory(dt_ns: int) -> Layout:
    b = _Builder().header("").strings(c.WHEEL_JOINTS).u32(2)
    for sec, nsec in ((0, 0), divmod(dt_ns, NS)):
        b.doubles(2).doubles(2).doubles(2).u32(0)  # positions, velocities, accelerations, effort
        b.u32(sec).u32(nsec)  # time_from_start
    return b.build()


def _odometry() -> Layout:
    b = _Builder().header(c.ODOM_FRAME).string(c.BASE_FRAME)
    b.value("d", "d").zeros(1)  # position x, y, z = 0
    b.zeros(2).value("d", "d")  # orientation x = y = 0, z, w
    b.zeros(36)  # pose covariance
    b.value("d").zeros(2)  # linear x, y = z = 0
    b.zeros(2).value("d")  # angular x = y = 0, z
    b.zeros(36)  # twist covariance
    return b.build()


_CLOCK = _Builder().value("i", "I").build()
_WHEELS = _joint_state(c.WHEEL_JOINTS)
_MOTORS = _joint_state(c.MOTOR_JOINTS)
_STATE = _joint_state(c.STATE_JOINTS, c.PROTOCOL)
_COMMAND = _joint_state(c.MOTOR_JOINTS, c.PROTOCOL)
_V3_SIDE = (_vector3_stamped(c.RIGHT_MOTOR), _vector3_stamped(c.LEFT_MOTOR))
_V3 = _vector3_stamped("")
_ODOM = _odometry()
_STATS = _Builder().header("").strings(c.PLANT_STATS_NAMES).doubles(4).u32(0).u32(0).build()
_F64 = _Builder().value("d").build()
_TWIST = _Builder().header(c.BASE_FRAME).value("d").zeros(2).zeros(2).value("d").build()


# --- encoders (content as epw_sil.step_msgs) -----------------------------------------------
def clock(stamp_ns: int) -> bytes:
    """rosgraph_msgs/Clock at ``stamp_ns``."""
    return _CLOCK.pack(*divmod(stamp_ns, NS))


PLANT_PAYLOAD_TOPICS = (
    c.DRIVE_STATE, c.CLOCK, c.WHEEL_STATES, c.MOTOR_STATES, c.RIGHT_MOTOR_CURRENT,
    c.LEFT_MOTOR_CURRENT, c.ODOM, c.GRADE,
)
"""The topics of :func:`plant_payloads`, in its order."""
VOLTAGE_PAYLOAD_TOPICS = (c.RIGHT_MOTOR_VOLTAGE, c.LEFT_MOTOR_VOLTAGE)
COMMAND_PAYLOAD_TOPICS = (c.DRIVE_COMMAND, c.SLIDING_SURFACE)
REFERENCE_PAYLOAD_TOPICS = (c.WHEEL_REFERENCE, c.STEERING_STATE)
_V3_RIGHT, _V3_LEFT = _V3_SIDE


def drive_state_payload(out: Any, stamp_ns: int) -> bytes:
    """The first of :func:`plant_payloads` (``/epw/drive/state``): what the plant sends
    before anything else of a sample."""
    sec, nsec = divmod(stamp_ns, NS)
    wa, ws, wt, cem, i_d, i_q = (out.wheel_angle, out.wheel_speed, out.wheel_torque, out.cem,
                                 out.i_d, out.i_q)
    return _STATE.pack(sec, nsec, wa[0], wa[1], i_d[0], i_d[1], ws[0], ws[1], i_q[0], i_q[1],
                       wt[0], wt[1], cem[0], cem[1])


def plant_rest_payloads(out: Any, stamp_ns: int) -> tuple[bytes, ...]:
    """The rest of :func:`plant_payloads`, after the drive state: (clock, wheel_states,
    motor_states, right current, left current, odom, grade)."""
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


def plant_payloads(out: Any, stamp_ns: int) -> tuple[bytes, ...]:
    """``step_msgs.plant_messages`` as bytes: (drive state, clock, wheel_states,
    motor_states, right current, left current, odom, grade)."""
    return (drive_state_payload(out, stamp_ns), *plant_rest_payloads(out, stamp_ns))


def voltage_payloads(applied: Any, stamp_ns: int) -> tuple[bytes, bytes]:
    """``step_msgs.voltage_messages`` as bytes: (right, left) applied voltage."""
    sec, nsec = divmod(stamp_ns, NS)
    vd, vq, mag = applied.v_d, applied.v_q, applied.magnitude
    return (
        _V3_RIGHT.pack(sec, nsec, vd[0], vq[0], mag[0]),
        _V3_LEFT.pack(sec, nsec, vd[1], vq[1], mag[1]),
    )


def command_payloads(cmd: Any, stamp_ns: int, tags: tuple[float, float] = (0.0, 0.0)
                     ) -> tuple[bytes, bytes]:
    """``step_msgs.command_messages`` as bytes: (drive command, sliding surface); the command
    carries ``tags`` (right, left) in ``effort`` (:mod:`epw_msgs_py.auth`)."""
    sec, nsec = divmod(stamp_ns, NS)
    vd, vq, sg = cmd.v_d, cmd.v_q, cmd.sigma
    return (
        _COMMAND.pack(sec, nsec, vd[0], vd[1], vq[0], vq[1], tags[0], tags[1]),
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
        _trajectory(dt_ns).pack(
            sec, nsec, p0[0], p0[1], v0[0], v0[1], a0[0], a0[1],
            p1[0], p1[1], v1[0], v1[1], a1[0], a1[1],
        ),
        _V3.pack(sec, nsec, delta_cmd, delta, delta_rate),
    )


def drive_command(stamp_ns: int, v_d: Pair, v_q: Pair, tags: Pair = (0.0, 0.0)) -> bytes:
    """One ``/epw/drive/cmd_voltage``: (right, left) v_d and v_q (V), the commander's tags."""
    sec, nsec = divmod(stamp_ns, NS)
    return _COMMAND.pack(sec, nsec, v_d[0], v_d[1], v_q[0], v_q[1], tags[0], tags[1])


def drive_state(stamp_ns: int, angle: Pair, speed: Pair, i_d: Pair, i_q: Pair,
                torque: Pair = (0.0, 0.0), cem: Pair = (0.0, 0.0)) -> bytes:
    """One ``/epw/drive/state`` (the plant's is in :func:`plant_payloads`)."""
    sec, nsec = divmod(stamp_ns, NS)
    return _STATE.pack(sec, nsec, angle[0], angle[1], i_d[0], i_d[1], speed[0], speed[1],
                       i_q[0], i_q[1], torque[0], torque[1], cem[0], cem[1])


def vector3_stamped(stamp_ns: int, x: float, y: float, z: float = 0.0) -> bytes:
    """geometry_msgs/Vector3Stamped with an empty frame id."""
    sec, nsec = divmod(stamp_ns, NS)
    return _V3.pack(sec, nsec, x, y, z)


def plant_stats(stamp_ns: int, late: int, missed: int, overruns: int, steps: int) -> bytes:
    """``/epw/plant/stats``: JointState, names ``contract.PLANT_STATS_NAMES``, positions the
    counts."""
    sec, nsec = divmod(stamp_ns, NS)
    return _STATS.pack(sec, nsec, float(late), float(missed), float(overruns), float(steps))


def float64(value: float) -> bytes:
    """std_msgs/Float64."""
    return _F64.pack(value)


def twist_stamped(stamp_ns: int, v: float, yaw_rate: float) -> bytes:
    """geometry_msgs/TwistStamped in base_link (linear.x, angular.z)."""
    sec, nsec = divmod(stamp_ns, NS)
    return _TWIST.pack(sec, nsec, v, yaw_rate)


def _cdr_string(text: str, size: int) -> bytes:
    """A CDR string at buffer offset ``size``: padding to 4, uint32 length with the NUL, the
    bytes and the NUL."""
    data = text.encode() + b"\0"
    return bytes(_pad(size, 4)) + _U32[1].pack(len(data)) + data


def diagnostic_array(stamp_ns: int, level: int, name: str, message: str, hardware_id: str,
                     values: Sequence[tuple[str, str]]) -> bytes:
    """diagnostic_msgs/DiagnosticArray with one status (``level`` 0 OK, 1 WARN, 2 ERROR,
    3 STALE) and its key/value pairs, frame id empty: a node's ``/diagnostics`` as bytes
    (about 10 µs for 25 values against about 250 µs through rclpy's message objects here)."""
    sec, nsec = divmod(stamp_ns, NS)
    parts = [ENCAPSULATION, _LE_TIME.pack(sec, nsec)]
    size = 12  # the empty frame id ends at 17: the status count is padded to 20
    for piece in (_cdr_string("", size), bytes(3) + _U32[1].pack(1), bytes([level])):
        parts.append(piece)
        size += len(piece)
    for text in (name, message, hardware_id):
        piece = _cdr_string(text, size)
        parts.append(piece)
        size += len(piece)
    piece = bytes(_pad(size, 4)) + _U32[1].pack(len(values))
    parts.append(piece)
    size += len(piece)
    for key, value in values:
        for text in (key, value):
            piece = _cdr_string(text, size)
            parts.append(piece)
            size += len(piece)
    return b"".join(parts)


# --- readers (any shape; CdrError) ---------------------------------------------------------
def read_vector3_stamped(b: bytes) -> tuple[int, float, float, float]:
    """geometry_msgs/Vector3Stamped of any frame id -> ``(stamp_ns, x, y, z)``."""
    try:
        if b[:2] == b"\x00\x01":  # the common little-endian case, inlined
            sec, nsec, n = _LE_HEADER.unpack_from(b, 4)
            o = 16 + n
            x, y, z = _LE_3D.unpack_from(b, o + (-(o - 4) & 7))
        else:
            k = _kind(b)
            sec, nsec, n = _ST[k]["iII"].unpack_from(b, 4)
            o = 16 + n
            x, y, z = _ST[k]["3d"].unpack_from(b, o + _pad(o, 8))
    except struct.error as err:
        raise CdrError(f"vector3_stamped: truncated CDR buffer of {len(b)} bytes") from err
    if n:
        return sec * NS + nsec, x, y, z
    raise CdrError("vector3_stamped: frame_id of length 0 (a CDR string holds its NUL)")


def read_float64(b: bytes) -> float:
    """std_msgs/Float64 -> data (the double is at payload offset 0)."""
    try:
        return _ST[_kind(b)]["d"].unpack_from(b, 4)[0]
    except struct.error as err:
        raise CdrError(f"float64: truncated CDR buffer of {len(b)} bytes") from err


class _Learner(_Builder):
    """Reads a message field by field and lays out its shape as it goes (its constants are
    the message's own bytes)."""

    def __init__(self, b: bytes) -> None:
        self.b, self.k = b, _kind(b)
        super().__init__(self.k == 0, skip_padding=True)
        self.parts = [("c", b[:4])]  # its encapsulation options too

    def count(self) -> int:
        self._align(4)
        (n,) = _U32[self.k].unpack_from(self.b, self.size)
        self._put(self.b[self.size:self.size + 4])
        return n

    def time(self) -> int:
        self._align(4)
        sec, nsec = _ST[self.k]["iI"].unpack_from(self.b, self.size)
        self.value("i", "I")
        return sec * NS + nsec

    def text(self) -> None:
        """A string (frame_id), kept as a constant."""
        n = self.count()
        if n == 0 or self.size + n > len(self.b):
            raise CdrError(f"string of {n} bytes at offset {self.size} overruns a "
                           f"{len(self.b)}-byte buffer")
        self._put(self.b[self.size:self.size + n])

    def texts(self) -> tuple[str, ...]:
        n = self.count()
        if n > len(self.b):
            raise CdrError(f"string sequence of {n} at offset {self.size} is longer than the "
                           "buffer")
        out = []
        for _ in range(n):
            start = self.size + 4 + _pad(self.size, 4)
            self.text()
            out.append(self.b[start:self.size - 1].decode("utf-8", "replace"))
        return tuple(out)

    def floats(self) -> tuple[float, ...]:
        """A float64 sequence, its values as slots."""
        n = self.count()
        if n == 0:
            return ()
        o = self.size + _pad(self.size, 8)
        if o + 8 * n > len(self.b):
            raise CdrError(f"float64 sequence of {n} at offset {o} overruns {len(self.b)} bytes")
        self.value(*"d" * n)
        return struct.unpack_from(f"{self.order}{n}d", self.b, o)


def _truncated(name: str, b: bytes, err: Exception) -> CdrError:
    return CdrError(f"{name}: truncated CDR buffer of {len(b)} bytes ({err})")


def read_odometry(b: bytes) -> tuple[int, float, float, float, float, float]:
    """nav_msgs/Odometry -> ``(stamp_ns, x, y, yaw, v, yaw_rate)`` (m, m, rad, m/s, rad/s);
    yaw from the quaternion, v = twist.linear.x, yaw_rate = twist.angular.z."""
    k = _kind(b)
    try:
        sec, nsec, n = _ST[k]["iII"].unpack_from(b, 4)
        o = 16 + n
        o += _pad(o, 4)
        (n,) = _U32[k].unpack_from(b, o)  # child_frame_id
        o += 4 + n
        o += _pad(o, 8)
        x, y, _z, qx, qy, qz, qw = _ST[k]["7d"].unpack_from(b, o)
        # the twist after the pose and its covariance
        vx, _vy, _vz, _wx, _wy, wz = _ST[k]["6d"].unpack_from(b, o + (7 + 36) * 8)
    except struct.error as err:
        raise _truncated("odometry", b, err) from err
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return sec * NS + nsec, x, y, yaw, vx, wz


class JointStateDecoder:
    """sensor_msgs/JointState -> ``(stamp_ns, names, position, velocity, effort)``.

    Keeps the layout of the last message: use one instance per topic.  The first message of
    a shape (frame_id, names, array lengths) is read field by field, later ones of the same
    shape with one ``unpack_from``.
    """

    def __init__(self) -> None:
        self.layout: Layout | None = None
        self.names: tuple[str, ...] = ()
        self.p = self.e = 0  # value index where velocity and effort start

    def __call__(
        self, b: bytes,
    ) -> tuple[int, tuple[str, ...], tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
        v = None if self.layout is None else self.layout.match(b)
        if v is not None:
            p, e = self.p, self.e
            return v[0] * NS + v[1], self.names, v[2:p], v[p:e], v[e:]
        try:
            r = _Learner(b)
            t = r.time()
            r.text()  # frame_id
            names = r.texts()
            pos, vel, eff = r.floats(), r.floats(), r.floats()
        except struct.error as err:
            raise _truncated("joint_state", b, err) from err
        self.layout, self.names = r.build(), names
        self.p, self.e = 2 + len(pos), 2 + len(pos) + len(vel)
        return t, names, pos, vel, eff


class JointTrajectoryDecoder:
    """trajectory_msgs/JointTrajectory -> ``(stamp_ns, joint_names, points)``, each point
    ``(positions, velocities, accelerations, effort, time_from_start_ns)``.  One instance per
    topic (see :class:`JointStateDecoder`)."""

    def __init__(self) -> None:
        self.layout: Layout | None = None
        self.names: tuple[str, ...] = ()
        self.spans: list[tuple[int, int, int, int, int]] = []

    def __call__(self, b: bytes) -> tuple[int, tuple[str, ...], list[Point]]:
        v = None if self.layout is None else self.layout.match(b)
        if v is not None:
            pts: list[Point] = []
            for i, j, k, m, s in self.spans:  # value index of each array and the time
                pts.append((v[i:j], v[j:k], v[k:m], v[m:s], v[s] * NS + v[s + 1]))
            return v[0] * NS + v[1], self.names, pts
        try:
            r = _Learner(b)
            t = r.time()
            r.text()  # frame_id
            names = r.texts()
            count = r.count()
            if count > len(b):
                raise CdrError(f"joint_trajectory: {count} points cannot fit in {len(b)} bytes")
            points: list[Point] = []
            spans, i = [], 2
            for _ in range(count):
                p, v, a, e = r.floats(), r.floats(), r.floats(), r.floats()
                points.append((p, v, a, e, r.time()))
                j, k, m = i + len(p), i + len(p) + len(v), i + len(p) + len(v) + len(a)
                spans.append((i, j, k, m, m + len(e)))
                i = m + len(e) + 2
        except struct.error as err:
            raise _truncated("joint_trajectory", b, err) from err
        self.layout, self.names, self.spans = r.build(), names, spans
        return t, names, points


# --- contract decoders (ContractError) -----------------------------------------------------
def _finite(vals: Sequence[float], field: str) -> None:
    s = sum(vals)
    if s - s != 0.0:
        for v in vals:
            if v - v != 0.0:
                raise ContractError(field, v, "must be finite (no NaN or inf)")
        raise ContractError(field, list(vals), "values too large (sum overflows)")


def _slow(data: bytes, topic: str) -> Any:
    cls = c.TOPICS[topic].msg_class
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
    v = _CLOCK.match(data)
    if v is None:
        return cv.from_clock(_slow(data, c.CLOCK))
    return _check_stamp(v[0], v[1])


def decode_wheel_states(data: bytes) -> tuple[int, Pair, Pair]:
    """/epw/wheel_states -> (stamp_ns, (α_r, α_l) rad, (ω_r, ω_l) rad/s)."""
    v = _WHEELS.match(data)
    if v is None:
        stamp, pos, vel, _ = cv.from_wheel_states(_slow(data, c.WHEEL_STATES))
        return stamp, pos, vel
    _finite(v[2:], "wheel_states")
    return _check_stamp(v[0], v[1]), (v[2], v[3]), (v[4], v[5])


def decode_vector3_stamped(data: bytes) -> tuple[int, float, float, float]:
    """Any Vector3Stamped -> (stamp_ns, x, y, z), finite."""
    try:
        v = read_vector3_stamped(data)
    except CdrError:
        return cv.from_vector3_stamped(_slow(data, c.RIGHT_MOTOR_CURRENT))
    _finite(v[1:], "vector")
    _check_stamp(*stamp_parts(data))
    return v


def _protocol_state(msg: Any, names: tuple[str, ...], what: str) -> tuple[Any, ...]:
    """A drive-protocol JointState (another layout than the encoders') checked and flattened
    to the encoders' slot order."""
    if msg.header.frame_id != c.PROTOCOL:
        raise ContractError("header.frame_id", msg.header.frame_id,
                            f"must be the drive protocol version {c.PROTOCOL!r} ({what})")
    st = msg.header.stamp
    vals = cv.from_named_arrays(msg, names)
    return (st.sec, st.nanosec, *vals)


def decode_drive_state(data: bytes) -> tuple[int, Pair, Pair, Pair, Pair]:
    """/epw/drive/state -> (stamp_ns, (α_r, α_l) rad, (ω_r, ω_l) rad/s, (i_d_r, i_d_l) A,
    (i_q_r, i_q_l) A), finite; header.frame_id must be :data:`contract.PROTOCOL`."""
    v = _STATE.match(data)
    if v is None:
        v = _protocol_state(_slow(data, c.DRIVE_STATE), c.STATE_JOINTS, "state")
    _finite(v[2:10], "drive_state")
    return _check_stamp(v[0], v[1]), (v[2], v[3]), (v[6], v[7]), (v[4], v[5]), (v[8], v[9])


def decode_drive_command(data: bytes) -> tuple[int, Pair, Pair, Pair]:
    """/epw/drive/cmd_voltage -> (stamp_ns, (v_d_r, v_d_l), (v_q_r, v_q_l), (tag_r, tag_l)).
    The names must be right_motor, left_motor and the frame id the protocol version; the
    values are *not* checked for finiteness (a NaN from the commander is a controller fault
    for the drive to act on, not a message to drop)."""
    v = _COMMAND.match(data)
    if v is None:
        v = _protocol_state(_slow(data, c.DRIVE_COMMAND), c.MOTOR_JOINTS, "command")
    return _check_stamp(v[0], v[1]), (v[2], v[3]), (v[4], v[5]), (v[6], v[7])


def decode_wheel_reference(data: bytes, dt_ns: int) -> tuple[int, int, Ref, Ref]:
    """/epw/wheel_reference -> (stamp_ns, dt_ns, ref0, ref1) in rad, rad/s, rad/s²."""
    v = _trajectory(dt_ns).match(data)
    if v is None:
        stamp, dt, p0, v0, a0, p1, v1, a1 = cv.from_wheel_reference(
            _slow(data, c.WHEEL_REFERENCE))
        return stamp, dt, (p0, v0, a0), (p1, v1, a1)
    _finite(v[2:], "points")
    return (
        _check_stamp(v[0], v[1]), dt_ns,
        ((v[2], v[3]), (v[4], v[5]), (v[6], v[7])),
        ((v[8], v[9]), (v[10], v[11]), (v[12], v[13])),
    )


def decode_float64(data: bytes, field: str = "data") -> float:
    """std_msgs/Float64 -> its finite value."""
    v = _F64.match(data)
    if v is None:
        return cv.from_float64(_slow(data, c.STEERING_ANGLE), field)
    if v[0] - v[0] != 0.0:
        raise ContractError(field, v[0], "must be finite (no NaN or inf)")
    return v[0]


def decode_twist_stamped(data: bytes) -> tuple[int, float, float]:
    """/epw/cmd_vel -> (stamp_ns, v m/s, yaw rate rad/s)."""
    v = _TWIST.match(data)
    if v is None:
        return cv.from_twist_stamped(_slow(data, c.CMD_VEL))
    _finite(v[2:], "twist")
    return _check_stamp(v[0], v[1]), v[2], v[3]


# --- lengths by a type's structure ---------------------------------------------------------
_SIZES = {
    "boolean": 1, "octet": 1, "char": 1, "uint8": 1, "int8": 1,
    "uint16": 2, "int16": 2, "wchar": 2,
    "uint32": 4, "int32": 4, "float": 4,
    "uint64": 8, "int64": 8, "double": 8, "long double": 16,
}
# ops: (element, count) with element a primitive's size, "s" (a string) or the ops of a
# message, and count None for a sequence (its count is in the bytes)
Ops = tuple[tuple[Any, int | None], ...]


class _UnsupportedError(Exception):
    pass


@cache
def _compile(cls: type) -> tuple[Ops, bool]:
    """Ops for ``cls`` and whether it contains a sequence of 8-byte values.  Single nested
    messages are inlined and runs of equal-size primitives merged, to walk fast."""
    ops: list[tuple[Any, int | None]] = []
    risky = False
    for t in cls.SLOT_TYPES:
        n: int | None = 1
        if isinstance(t, d.Array | d.AbstractSequence):
            n, t = (t.size if isinstance(t, d.Array) else None), t.value_type
        if isinstance(t, d.BasicType):
            elem: Any = _SIZES[t.typename]
            risky |= n is None and elem > 4
        elif isinstance(t, d.AbstractString) and not isinstance(t, d.AbstractWString):
            elem = "s"
        elif isinstance(t, d.NamespacedType):
            elem, r = _compile(cv.message_class("/".join((*t.namespaces, t.name))))
            risky |= r
        else:
            raise _UnsupportedError(repr(t))
        for op in (elem if n == 1 and isinstance(elem, tuple) else ((elem, n),)):
            last = ops[-1] if ops else (None, None)
            if isinstance(op[0], int) and op[0] == last[0] and None not in (op[1], last[1]):
                ops[-1] = (op[0], last[1] + op[1])
            else:
                ops.append(op)
    return tuple(ops), risky


def _walk(buf: bytes, pos: int, ops: Ops, u32: struct.Struct) -> int:
    for elem, n in ops:
        if n is None:  # a sequence: its count first
            pos += _pad(pos, 4)
            (n,) = u32.unpack_from(buf, pos)
            pos += 4
        if elem.__class__ is int:
            if n:
                pos += _pad(pos, elem) + elem * n
        elif elem == "s":
            for _ in range(n):
                pos += _pad(pos, 4)
                (k,) = u32.unpack_from(buf, pos)
                pos += 4 + k
        else:
            for _ in range(n):
                pos = _walk(buf, pos, elem, u32)
    return pos


@cache
def _ops(cls: type) -> Ops | None:
    try:
        return _compile(cls)[0]
    except (_UnsupportedError, AttributeError, EpwError, KeyError):
        return None


def message_end(b: bytes, type_name: str) -> int | None:
    """Length in bytes of the CDR message of ``type_name`` in ``b`` (the encapsulation header
    included), or None for a type this module cannot walk.  Bytes past it are not part of the
    message."""
    try:
        ops = _ops(cv.message_class(type_name))
    except EpwError:  # no Python class for the type
        return None
    if ops is None:
        return None
    try:
        end = _walk(b, 4, ops, _U32[_kind(b)])
    except struct.error as err:
        raise _truncated(type_name, b, err) from err
    if end > len(b):
        raise CdrError(f"{type_name}: truncated CDR buffer of {len(b)} bytes (needs {end})")
    return end


@cache
def _plan(cls: type) -> tuple[Ops, tuple[str, ...]] | None:
    """How :func:`serialize` cuts rclpy's bytes of ``cls``: None if no 8-byte sequence is in
    it (rclpy's size is exact), else its ops and, if all such sequences are direct fields,
    their names (when none is empty, the size is exact too)."""
    ops = _ops(cls)
    if ops is None or not _compile(cls)[1]:
        return None
    top = []
    for name, t in zip(cls.get_fields_and_field_types(), cls.SLOT_TYPES, strict=True):
        v = t.value_type if isinstance(t, d.Array | d.AbstractSequence) else t
        if isinstance(v, d.NamespacedType) and _compile(cv.message_class(
                "/".join((*v.namespaces, v.name))))[1]:
            return ops, ()
        if isinstance(t, d.AbstractSequence) and isinstance(v, d.BasicType):
            top += [name] if _SIZES[v.typename] > 4 else []
    return ops, tuple(top)


def serialize(msg: Any) -> bytes:
    """CDR bytes of ``msg`` (rclpy's serializer; no rclpy.init needed), cut to the message's
    exact length where rclpy returns trailing estimate bytes."""
    data = serialize_message(msg)
    plan = _plan(type(msg))
    if plan is None or data[:2] != b"\x00\x01":  # rclpy writes little endian
        return data
    if plan[1] and all(len(getattr(msg, name)) for name in plan[1]):
        return data
    try:
        end = _walk(data, 4, plan[0], _U32[1])
    except struct.error:
        return data
    return data[:end] if end < len(data) else data


@cache
def fixed_length(cls: type) -> int | None:
    """CDR length (with the 4-byte encapsulation header) of every message of type ``cls`` if
    the type has no strings or sequences, else None."""
    ops = _ops(cls)
    try:
        return None if ops is None else _walk(b"", 4, ops, _U32[1])  # reads no count
    except struct.error:  # it had to read one
        return None
