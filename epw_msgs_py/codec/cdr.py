"""CDR basics: the encapsulation, stamps, and :class:`Layout`, a message shape as one
:class:`struct.Struct` (built by :class:`_Builder`)."""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from typing import Any

from epw_core.errors import EpwError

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

    def const(self, code: str, v: int) -> _Builder:
        """A constant of ``struct`` code ``code``, aligned to its size."""
        self._align(struct.calcsize("<" + code))
        self._put(struct.pack(self.order + code, v))
        return self

    def at(self, offset: int) -> _Builder:
        """Lay out from buffer ``offset`` (the encapsulation's 4 bytes included) instead of
        the start: a piece of a message whose length before it varies (its alignment is
        that of ``offset``)."""
        self.parts = [("c", b"")]
        self.size = offset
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
        fmt, env = order, {}
        slots: list[Any] = []
        consts: list[Any] = []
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
