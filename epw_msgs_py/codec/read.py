"""The analysis' readers (``read_*``, the ``*Decoder`` classes): any frame, names, array
lengths and byte order, a topic's layout learned from its first message; :class:`CdrError`."""

from __future__ import annotations

import math
import struct

from epw_msgs_py.codec.cdr import (
    _LE_3D,
    _LE_HEADER,
    _ST,
    _U32,
    NS,
    CdrError,
    Layout,
    Point,
    _Builder,
    _kind,
    _pad,
)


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
