"""Fast decoders of the few CDR layouts the analysis reads, straight from the bytes.

Classic (XCDR1) CDR as ROS 2 writes it: a 4-byte encapsulation header (``00 01`` little
endian, ``00 00`` big endian), then the payload; every primitive is aligned to its own size
*relative to the payload start* (byte 4); a string is a uint32 length (including the NUL) and
its bytes; a sequence is a uint32 count and its elements (no padding when it is empty);
fixed arrays (Odometry's covariances) have no count.  Nested structs add no alignment of their
own.  Decoders read only what they need and ignore bytes after the structure (rclpy's
``serialize_message`` can leave a few trailing bytes, see :func:`message_end`).

Each decoder returns plain floats/ints; a buffer too short for its layout, or an
encapsulation other than plain CDR, raises :class:`CdrError`.  ``tests/test_analysis_cdr.py``
checks every decoder against rclpy's deserializer.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable

from epw_msgs_py.errors import EpwError

__all__ = [
    "CdrError", "stamp_ns", "clock_ns", "float64", "vector3_stamped", "joint_state",
    "joint_trajectory", "odometry", "message_end", "DECODERS", "JointStateDecoder",
    "JointTrajectoryDecoder", "decoder_for",
]

NS_PER_S = 1_000_000_000


class CdrError(EpwError):
    """A buffer that is not plain CDR of the expected layout (too short or wrong kind)."""


_LE = {
    "I": struct.Struct("<I"), "iI": struct.Struct("<iI"), "iII": struct.Struct("<iII"),
    "d": struct.Struct("<d"), "2d": struct.Struct("<2d"), "3d": struct.Struct("<3d"),
    "7d": struct.Struct("<7d"), "6d": struct.Struct("<6d"),
}
_BE = {k: struct.Struct(">" + v.format[1:]) for k, v in _LE.items()}


def _formats(b: bytes) -> dict[str, struct.Struct]:
    if len(b) < 4:
        raise CdrError(f"CDR buffer of {len(b)} bytes has no encapsulation header")
    kind = b[1]
    if b[0] != 0 or kind > 1:
        raise CdrError(
            f"CDR encapsulation {b[:2].hex()} is not plain CDR (00 00 / 00 01); "
            "XCDR2 and parameter-list encodings are not supported"
        )
    return _LE if kind == 1 else _BE


def _a4(o: int) -> int:
    """Next buffer offset aligned to 4 relative to the payload (the buffer offset o >= 4)."""
    return o + (-(o - 4) & 3)


def _a8(o: int) -> int:
    return o + (-(o - 4) & 7)


def _header(b: bytes, f: dict[str, struct.Struct]) -> tuple[int, int]:
    """(stamp_ns, offset after frame_id) of a std_msgs/Header at the payload start."""
    sec, nsec, n = f["iII"].unpack_from(b, 4)
    return sec * NS_PER_S + nsec, 16 + n


def _string(b: bytes, o: int, f: dict[str, struct.Struct]) -> tuple[str, int]:
    o = _a4(o)
    (n,) = f["I"].unpack_from(b, o)
    o += 4
    end = o + n
    if end > len(b) or n == 0:
        raise CdrError(f"string of {n} bytes at offset {o} overruns a {len(b)}-byte buffer")
    return b[o:end - 1].decode("utf-8", "replace"), end


def _strings(b: bytes, o: int, f: dict[str, struct.Struct]) -> tuple[tuple[str, ...], int]:
    o = _a4(o)
    (count,) = f["I"].unpack_from(b, o)
    o += 4
    if count > len(b):
        raise CdrError(f"string sequence of {count} at offset {o} is longer than the buffer")
    out = []
    for _ in range(count):
        s, o = _string(b, o, f)
        out.append(s)
    return tuple(out), o


def _doubles(b: bytes, o: int, f: dict[str, struct.Struct]) -> tuple[tuple[float, ...], int]:
    o = _a4(o)
    (count,) = f["I"].unpack_from(b, o)
    o += 4
    if count == 0:
        return (), o
    o = _a8(o)
    end = o + 8 * count
    if end > len(b):
        raise CdrError(f"float64 sequence of {count} at offset {o} overruns {len(b)} bytes")
    fmt = ("<" if f is _LE else ">") + f"{count}d"
    return struct.unpack_from(fmt, b, o), end


def _guard(fn: Callable[..., object]) -> Callable[..., object]:
    """Turn struct's 'buffer too small' into CdrError naming the layout."""
    name = fn.__name__

    def wrapped(b: bytes) -> object:
        try:
            return fn(b)
        except struct.error as err:
            raise CdrError(f"{name}: truncated CDR buffer of {len(b)} bytes ({err})") from err

    wrapped.__name__ = name
    wrapped.__doc__ = fn.__doc__
    wrapped.__wrapped__ = fn  # type: ignore[attr-defined]
    return wrapped


def stamp_ns(b: bytes) -> int:
    """Header stamp (ns) of any message that starts with a std_msgs/Header."""
    try:
        sec, nsec = _formats(b)["iI"].unpack_from(b, 4)
    except struct.error as err:
        raise CdrError(f"stamp_ns: truncated CDR buffer of {len(b)} bytes") from err
    return sec * NS_PER_S + nsec


def clock_ns(b: bytes) -> int:
    """rosgraph_msgs/Clock -> time (ns)."""
    return stamp_ns(b)


def float64(b: bytes) -> float:
    """std_msgs/Float64 -> data (the double is at payload offset 0)."""
    try:
        return _formats(b)["d"].unpack_from(b, 4)[0]
    except struct.error as err:
        raise CdrError(f"float64: truncated CDR buffer of {len(b)} bytes") from err


def vector3_stamped(b: bytes) -> tuple[int, float, float, float]:
    """geometry_msgs/Vector3Stamped -> ``(stamp_ns, x, y, z)``."""
    if b[:2] == b"\x00\x01":  # the common little-endian case, inlined
        try:
            sec, nsec, n = _LE_III.unpack_from(b, 4)
            o = 16 + n
            x, y, z = _LE_3D.unpack_from(b, o + (-(o - 4) & 7))
        except struct.error as err:
            raise CdrError(f"vector3_stamped: truncated CDR buffer of {len(b)} bytes") from err
        return sec * NS_PER_S + nsec, x, y, z
    f = _formats(b)
    try:
        t, o = _header(b, f)
        x, y, z = f["3d"].unpack_from(b, _a8(o))
    except struct.error as err:
        raise CdrError(f"vector3_stamped: truncated CDR buffer of {len(b)} bytes") from err
    return t, x, y, z


_LE_III = _LE["iII"]
_LE_3D = _LE["3d"]


def _names_end(b: bytes, f: dict[str, struct.Struct]) -> tuple[int, tuple[str, ...], int]:
    t, o = _header(b, f)
    names, o = _strings(b, o, f)
    return t, names, o


class _Shape:
    """A compiled layout: everything after the header and names as one ``struct.Struct``."""

    __slots__ = ("key", "ne", "st", "sel", "want", "names", "spans")

    def __init__(self, b: bytes, ne: int, names: tuple[str, ...], toks: list[str],
                 counts: list[int]) -> None:
        parts, o, idx, i = ["<" if b[1] == 1 else ">"], ne, [], 0
        for tok in toks:
            if tok == "I":
                pad = -(o - 4) & 3
                parts.append("x" * pad + "I")
                o += pad + 4
                idx.append(i)
                i += 1
            elif tok == "T":  # builtin_interfaces/Time or Duration
                pad = -(o - 4) & 3
                parts.append("x" * pad + "iI")
                o += pad + 8
                i += 2
            else:  # "<n>d"
                n = int(tok[:-1])
                pad = -(o - 4) & 7
                parts.append("x" * pad + f"{n}d")
                o += pad + 8 * n
                i += n
        self.key = b[12:ne]
        self.ne = ne
        self.st = struct.Struct("".join(parts))
        self.sel = tuple(idx)
        self.want = tuple(counts)
        self.names = names
        self.spans: list[tuple[int, int]] = []

    def match(self, b: bytes) -> tuple[float | int, ...] | None:
        """The flat values after the names, or None if ``b`` is not of this shape."""
        ne = self.ne
        if b[12:ne] != self.key or len(b) < ne + self.st.size:
            return None
        vals = self.st.unpack_from(b, ne)
        for j, c in zip(self.sel, self.want):
            if vals[j] != c:
                return None
        return vals

    def hit(self, b: bytes) -> tuple[int, tuple[float | int, ...]] | None:
        """``(stamp_ns, flat values)`` if ``b`` is of this shape, else None."""
        try:
            vals = self.match(b)
        except struct.error:
            return None
        if vals is None:
            return None
        sec, nsec = (_LE_II if b[1] == 1 else _BE_II).unpack_from(b, 4)
        return sec * NS_PER_S + nsec, vals


def _seq_tokens(counts: list[int]) -> list[str]:
    return ["I"] + ([f"{counts[0]}d"] if counts[0] else [])


class JointStateDecoder:
    """sensor_msgs/JointState -> ``(stamp_ns, names, position, velocity, effort)``.

    Keeps the layout of the last message: use one instance per topic.  The first message of
    a shape (frame_id, names, array lengths) is parsed field by field, later ones of the same
    shape with one ``unpack_from``.
    """

    def __init__(self) -> None:
        self.shape: _Shape | None = None

    def __call__(
        self, b: bytes,
    ) -> tuple[int, tuple[str, ...], tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
        sh = self.shape
        hit = None if sh is None else sh.hit(b)
        if hit is not None:
            t, vals = hit
            (p0, p1), (v0, v1), (e0, e1) = sh.spans
            return t, sh.names, vals[p0:p1], vals[v0:v1], vals[e0:e1]
        try:
            f = _formats(b)
            t, names, ne = _names_end(b, f)
            pos, o = _doubles(b, ne, f)
            vel, o = _doubles(b, o, f)
            eff, o = _doubles(b, o, f)
        except struct.error as err:
            raise CdrError(f"joint_state: truncated CDR buffer of {len(b)} bytes") from err
        arrays = (pos, vel, eff)
        toks: list[str] = []
        spans, i = [], 0
        for arr in arrays:
            toks.append("I")
            i += 1
            if arr:
                toks.append(f"{len(arr)}d")
            spans.append((i, i + len(arr)))
            i += len(arr)
        sh = _Shape(b, ne, names, toks, [len(arr) for arr in arrays])
        sh.spans = spans
        self.shape = sh
        return t, names, pos, vel, eff


class JointTrajectoryDecoder:
    """trajectory_msgs/JointTrajectory -> ``(stamp_ns, joint_names, points)``, each point
    ``(positions, velocities, accelerations, effort, time_from_start_ns)``.  One instance per
    topic (see :class:`JointStateDecoder`)."""

    def __init__(self) -> None:
        self.shape: _Shape | None = None
        self.layout: list[list[int]] = []

    def __call__(self, b: bytes) -> tuple[int, tuple[str, ...], list[Point]]:
        sh = self.shape
        hit = None if sh is None else sh.hit(b)
        if hit is not None:
            t, vals = hit
            pts: list[Point] = []
            for p in self.layout:
                arr = [vals[s:e] for s, e in zip(p[0:8:2], p[1:8:2])]
                s = p[8]
                pts.append((arr[0], arr[1], arr[2], arr[3], vals[s] * NS_PER_S + vals[s + 1]))
            return t, sh.names, pts
        try:
            t, names, pts, ne = _joint_trajectory_slow(b)
        except struct.error as err:
            raise CdrError(f"joint_trajectory: truncated CDR buffer of {len(b)} bytes") from err
        toks, counts = ["I"], [len(pts)]
        for p in pts:
            for a in p[:4]:
                toks.append("I")
                counts.append(len(a))
                if a:
                    toks.append(f"{len(a)}d")
            toks.append("T")
        sh = _Shape(b, ne, names, toks, counts)
        # value index ranges of every array and of time_from_start, point by point
        layout, i = [], 1
        for p in pts:
            entry: list[int] = []
            for a in p[:4]:
                i += 1  # the count
                entry += [i, i + len(a)]
                i += len(a)
            entry.append(i)
            i += 2
            layout.append(entry)
        self.shape, self.layout = sh, layout
        return t, names, pts


def _joint_trajectory_slow(b: bytes) -> tuple[int, tuple[str, ...], list[Point], int]:
    f = _formats(b)
    t, names, ne = _names_end(b, f)
    o = _a4(ne)
    (count,) = f["I"].unpack_from(b, o)
    o += 4
    if count > len(b):
        raise CdrError(f"joint_trajectory: {count} points cannot fit in {len(b)} bytes")
    points: list[Point] = []
    for _ in range(count):
        p, o = _doubles(b, o, f)
        v, o = _doubles(b, o, f)
        a, o = _doubles(b, o, f)
        e, o = _doubles(b, o, f)
        o = _a4(o)
        sec, nsec = f["iI"].unpack_from(b, o)
        o += 8
        points.append((p, v, a, e, sec * NS_PER_S + nsec))
    return t, names, points, ne


Point = tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...], tuple[float, ...], int]
_LE_II = _LE["iI"]
_BE_II = _BE["iI"]


def joint_state(
    b: bytes,
) -> tuple[int, tuple[str, ...], tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    """sensor_msgs/JointState -> ``(stamp_ns, names, position, velocity, effort)``."""
    return JointStateDecoder()(b)


def joint_trajectory(b: bytes) -> tuple[int, tuple[str, ...], list[Point]]:
    """trajectory_msgs/JointTrajectory -> ``(stamp_ns, joint_names, points)``."""
    return JointTrajectoryDecoder()(b)


@_guard
def odometry(b: bytes) -> tuple[int, float, float, float, float, float]:
    """nav_msgs/Odometry -> ``(stamp_ns, x, y, yaw, v, yaw_rate)`` (m, m, rad, m/s, rad/s);
    yaw from the quaternion, v = twist.linear.x, yaw_rate = twist.angular.z."""
    f = _formats(b)
    t, o = _header(b, f)
    _child, o = _string(b, o, f)
    o = _a8(o)
    x, y, _z, qx, qy, qz, qw = f["7d"].unpack_from(b, o)
    o += 7 * 8 + 36 * 8  # pose, pose covariance
    vx, _vy, _vz, _wx, _wy, wz = f["6d"].unpack_from(b, o)
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return t, x, y, yaw, vx, wz


_FIXED_END = {
    "rosgraph_msgs/msg/Clock": lambda b: 12,
    "std_msgs/msg/Float64": lambda b: 12,
}


def message_end(b: bytes, type_name: str) -> int | None:
    """Length in bytes of the CDR structure of ``type_name`` in ``b`` (the encapsulation
    header included), or None for a type this module does not know.  Bytes past it are not
    part of the message."""
    if type_name in _FIXED_END:
        return _FIXED_END[type_name](b)
    f = _formats(b)
    try:
        if type_name == "geometry_msgs/msg/Vector3Stamped":
            _t, o = _header(b, f)
            return _a8(o) + 24
        if type_name == "sensor_msgs/msg/JointState":
            _t, o = _header(b, f)
            _n, o = _strings(b, o, f)
            for _ in range(3):
                _v, o = _doubles(b, o, f)
            return o
        if type_name == "trajectory_msgs/msg/JointTrajectory":
            _t, o = _header(b, f)
            _n, o = _strings(b, o, f)
            o = _a4(o)
            (count,) = f["I"].unpack_from(b, o)
            o += 4
            for _ in range(count):
                for _ in range(4):
                    _v, o = _doubles(b, o, f)
                o = _a4(o) + 8
            return o
        if type_name == "nav_msgs/msg/Odometry":
            _t, o = _header(b, f)
            _c, o = _string(b, o, f)
            return _a8(o) + (7 + 36 + 6 + 36) * 8
    except struct.error as err:
        raise CdrError(f"{type_name}: truncated CDR buffer of {len(b)} bytes") from err
    return None


DECODERS: dict[str, Callable[[bytes], object]] = {
    "rosgraph_msgs/msg/Clock": clock_ns,
    "std_msgs/msg/Float64": float64,
    "geometry_msgs/msg/Vector3Stamped": vector3_stamped,
    "sensor_msgs/msg/JointState": joint_state,
    "trajectory_msgs/msg/JointTrajectory": joint_trajectory,
    "nav_msgs/msg/Odometry": odometry,
}
"""ROS type name -> decoder of this module (stateless; see :func:`decoder_for`)."""


def decoder_for(type_name: str) -> Callable[[bytes], object] | None:
    """A decoder for one topic of ``type_name`` (a fresh caching instance where there is
    one), or None for a type this module does not decode."""
    if type_name == "sensor_msgs/msg/JointState":
        return JointStateDecoder()
    if type_name == "trajectory_msgs/msg/JointTrajectory":
        return JointTrajectoryDecoder()
    return DECODERS.get(type_name)
