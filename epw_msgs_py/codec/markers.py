"""visualization_msgs/MarkerArray in CDR (Jazzy's Marker), for the 3D scene.

:func:`encode_marker_array` packs each marker's fields before its points with one
precompiled :class:`struct.Struct` (cached by the marker's constant fields and its offset's
alignment), the points as bytes, and the fields after them (all default) as constant bytes.
A frame of the chair (3 markers and a 1,000-point path) takes about a tenth of the time of
packing the same fields one ``struct.pack`` at a time.  The layouts are the codec's own
(:class:`~epw_msgs_py.codec.cdr.Layout`).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache

from epw_msgs_py.codec.cdr import ENCAPSULATION, NS, Layout, _Builder, _pad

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


@cache
def _head(o8: int, frame: str, ns: str, id_: int, type_: int) -> tuple[Layout, int]:
    """A marker's fields up to its points' count, from an offset ≡ ``o8`` (mod 8): its
    layout (17 values: stamp, pose, scale, color, count) and the offset after it (mod 8)."""
    b = _Builder().at(8 + o8).header(frame)
    b.string(ns).const("i", id_).const("i", type_).const("i", ADD)
    b.value(*"d" * 10, *"f" * 4)  # pose (position, orientation), scale; color
    b.const("i", 0).const("I", 0).const("B", 0)  # lifetime, frame_locked
    b.value("I")  # the points' count
    return b.build(), b.size % 8


@cache
def _tail(o8: int) -> tuple[bytes, int]:
    """A marker's fields after its points, all default, from an offset ≡ ``o8`` (mod 8)."""
    b = _Builder().at(8 + o8).const("I", 0).string("")  # colors, texture_resource
    b.header("").string("").const("I", 0)  # texture: stamp 0, frame_id, format, data
    b.const("I", 0).string("").string("")  # uv_coordinates, text, mesh_resource
    b.string("").const("I", 0).const("B", 0)  # mesh_file; mesh_use_embedded_materials
    return b.build().pack(0, 0), b.size % 8


def encode_marker_array(markers: Sequence[Marker], stamp_ns: int, frame: str) -> bytes:
    """visualization_msgs/MarkerArray in CDR, every marker ADD, stamped ``stamp_ns``, in
    ``frame``, lifetime 0 (until replaced), not frame-locked."""
    sec, nsec = divmod(stamp_ns, NS)
    out: list[bytes | bytearray] = [ENCAPSULATION, struct.pack("<I", len(markers))]
    o8 = 0  # the offset after the count, mod 8
    for m in markers:
        head, o8 = _head(o8, frame, m.ns, m.id, m.type)
        pts = m.points if isinstance(m.points, (bytes, bytearray)) else pack_points(m.points)
        n = len(pts) // 24
        out.append(head.pack(sec, nsec, *m.position, *m.orientation, *m.scale, *m.color, n))
        if n:
            pad = _pad(8 + o8, 8)
            out.append(bytes(pad))
            out.append(pts)
            o8 = (o8 + pad + len(pts)) % 8
        tail, o8 = _tail(o8)
        out.append(tail)
    return b"".join(out)
