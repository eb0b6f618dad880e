"""visualization_msgs/MarkerArray in CDR (Jazzy's Marker), for the 3D scene.

:func:`encode_marker_array` packs each marker's fields before its points with one
precompiled :class:`struct.Struct` (cached by the marker's constant fields and its offset's
alignment), the points as bytes, and the fields after them (all default) as constant bytes.
A frame of the chair (3 markers and a 1,000-point path) takes about a tenth of the time of
packing the same fields one ``struct.pack`` at a time.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache

from epw_msgs_py.codec.cdr import ENCAPSULATION, NS, _pad

CUBE, CYLINDER, LINE_STRIP = 1, 3, 4  # visualization_msgs/Marker types
ADD = 0

Color = tuple[float, float, float, float]
Points = Sequence[tuple[float, float, float]] | bytes | bytearray
"""A marker's points: (x, y, z) tuples in m, or the same already packed as little-endian
float64 triples (what a growing path keeps, so a frame does not repack it)."""


@dataclass(frozen=True)
class Marker:
    """The fields of a visualization_msgs/Marker the scene sets (the rest stay default)."""

    ns: str
    id: int
    type: int
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)  # x, y, z, w
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    color: Color = (1.0, 1.0, 1.0, 1.0)
    points: Points = ()


def pack_points(points: Sequence[tuple[float, float, float]]) -> bytes:
    """(x, y, z) points (m) as little-endian float64 triples."""
    return struct.pack(f"<{3 * len(points)}d", *(v for p in points for v in p))


class _Asm:
    """Lays out fields from buffer offset ``o`` (the encapsulation's 4 bytes included): a
    struct format, and for each field its constant or None (a value given at pack time)."""

    def __init__(self, o: int) -> None:
        self.o = o
        self.fmt = "<"
        self.fields: list[object] = []

    def _field(self, code: str, size: int, const: object) -> None:
        pad = _pad(self.o, size)
        self.fmt += f"{pad}x{code}" if pad else code
        self.o += pad + size
        self.fields.append(const)

    def value(self, code: str, n: int = 1) -> _Asm:
        for _ in range(n):
            self._field(code, struct.calcsize("<" + code), None)
        return self

    def const(self, code: str, v: int) -> _Asm:
        self._field(code, struct.calcsize("<" + code), v)
        return self

    def string(self, s: str) -> _Asm:
        data = s.encode() + b"\0"
        self.const("I", len(data))
        self.fmt += f"{len(data)}s"
        self.o += len(data)
        self.fields.append(data)
        return self


@cache
def _head(o8: int, frame: str, ns: str, id_: int, type_: int
          ) -> tuple[struct.Struct, tuple[object, ...], tuple[int, ...], int]:
    """A marker's fields up to its points' count, from an offset ≡ ``o8`` (mod 8): the
    struct, its constant fields, where the 17 values go, and the offset after it (mod 8)."""
    a = _Asm(8 + o8)
    a.value("i").value("I").string(frame)  # header: stamp, frame_id
    a.string(ns).const("i", id_).const("i", type_).const("i", ADD)
    a.value("d", 10).value("f", 4)  # pose (position, orientation), scale; color
    a.const("i", 0).const("I", 0).const("B", 0)  # lifetime, frame_locked
    a.value("I")  # the points' count
    slots = tuple(i for i, f in enumerate(a.fields) if f is None)
    return struct.Struct(a.fmt), tuple(a.fields), slots, a.o % 8


@cache
def _tail(o8: int) -> tuple[bytes, int]:
    """A marker's fields after its points, all default, from an offset ≡ ``o8`` (mod 8)."""
    a = _Asm(8 + o8)
    a.const("I", 0).string("")  # colors, texture_resource
    a.const("i", 0).const("I", 0).string("").string("").const("I", 0)  # texture
    a.const("I", 0).string("").string("")  # uv_coordinates, text, mesh_resource
    a.string("").const("I", 0).const("B", 0)  # mesh_file; mesh_use_embedded_materials
    return struct.pack(a.fmt, *a.fields), a.o % 8


def encode_marker_array(markers: Sequence[Marker], stamp_ns: int, frame: str) -> bytes:
    """visualization_msgs/MarkerArray in CDR, every marker ADD, stamped ``stamp_ns``, in
    ``frame``, lifetime 0 (until replaced), not frame-locked."""
    sec, nsec = divmod(stamp_ns, NS)
    out: list[bytes | bytearray] = [ENCAPSULATION, struct.pack("<I", len(markers))]
    o8 = 0  # the offset after the count, mod 8
    for m in markers:
        st, fields, slots, o8 = _head(o8, frame, m.ns, m.id, m.type)
        pts = m.points if isinstance(m.points, (bytes, bytearray)) else pack_points(m.points)
        n = len(pts) // 24
        args = list(fields)
        for i, v in zip(slots, (sec, nsec, *m.position, *m.orientation, *m.scale, *m.color, n),
                        strict=True):
            args[i] = v
        out.append(st.pack(*args))
        if n:
            pad = _pad(8 + o8, 8)
            out.append(bytes(pad))
            out.append(pts)
            o8 = (o8 + pad + len(pts)) % 8
        tail, o8 = _tail(o8)
        out.append(tail)
    return b"".join(out)
