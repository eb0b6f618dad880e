"""Exact length of a CDR-serialized ROS message.

``rclpy.serialization.serialize_message`` (rmw_fastrtps) returns a buffer of the *estimated*
size, and the estimate counts 8-byte alignment for empty sequences of 8-byte values (e.g. the
empty ``effort`` of a JointTrajectoryPoint).  The payload is correct but followed by a few
uninitialized bytes, which strict readers (rosbags) reject.  :func:`exact_length` walks the
bytes by the type's structure to find where the message really ends; it is only needed for
types containing such sequences.
"""

from __future__ import annotations

import importlib
import struct
from functools import cache
from typing import Any

from rosidl_parser import definition as d

_SIZES = {
    "boolean": 1, "octet": 1, "char": 1, "uint8": 1, "int8": 1,
    "uint16": 2, "int16": 2, "wchar": 2,
    "uint32": 4, "int32": 4, "float": 4,
    "uint64": 8, "int64": 8, "double": 8, "long double": 16,
}
_U32 = struct.Struct("<I")

# ops: ("p", size, count) primitives; ("s", count) strings; ("m", ops, count) messages;
# ("ps", size) / ("ss",) / ("ms", ops) sequences of those.
Ops = tuple[tuple[Any, ...], ...]


class _UnsupportedError(Exception):
    pass


def _msg_class(t: d.NamespacedType) -> type:
    return getattr(importlib.import_module(".".join(t.namespaces)), t.name)


@cache
def _compile(cls: type) -> tuple[Ops, bool]:
    """Ops for ``cls`` and whether it contains a sequence of 8-byte values.  Single nested
    messages are inlined and runs of equal-size primitives merged, to walk fast."""
    ops: list[tuple[Any, ...]] = []
    risky = False

    def add(op: tuple[Any, ...]) -> None:
        last = ops[-1] if ops else None
        if op[0] == "p" and last is not None and last[0] == "p" and last[1] == op[1]:
            ops[-1] = ("p", op[1], last[2] + op[2])
        else:
            ops.append(op)

    for t in cls.SLOT_TYPES:
        count = 1
        if isinstance(t, d.Array):
            count, t = t.size, t.value_type
        elif isinstance(t, d.AbstractSequence):
            v = t.value_type
            if isinstance(v, d.BasicType):
                size = _SIZES[v.typename]
                risky |= size > 4
                add(("ps", size))
            elif isinstance(v, d.AbstractString) and not isinstance(v, d.AbstractWString):
                add(("ss",))
            elif isinstance(v, d.NamespacedType):
                sub, r = _compile(_msg_class(v))
                risky |= r
                add(("ms", sub))
            else:
                raise _UnsupportedError(repr(v))
            continue
        if isinstance(t, d.BasicType):
            add(("p", _SIZES[t.typename], count))
        elif isinstance(t, d.AbstractString) and not isinstance(t, d.AbstractWString):
            add(("s", count))
        elif isinstance(t, d.NamespacedType):
            sub, r = _compile(_msg_class(t))
            risky |= r
            if count == 1:
                for op in sub:
                    add(op)
            else:
                add(("m", sub, count))
        else:
            raise _UnsupportedError(repr(t))
    return tuple(ops), risky


def _walk(buf: bytes, pos: int, ops: Ops) -> int:
    for op in ops:
        kind = op[0]
        if kind == "p":
            size, count = op[1], op[2]
            if size > 1:
                pos += -(pos - 4) % size
            pos += size * count
        elif kind == "ps":
            pos += -(pos - 4) % 4
            (n,) = _U32.unpack_from(buf, pos)
            pos += 4
            if n:
                size = op[1]
                pos += -(pos - 4) % size
                pos += size * n
        elif kind == "s" or kind == "ss":
            if kind == "ss":
                pos += -(pos - 4) % 4
                (count,) = _U32.unpack_from(buf, pos)
                pos += 4
            else:
                count = op[1]
            for _ in range(count):
                pos += -(pos - 4) % 4
                (n,) = _U32.unpack_from(buf, pos)
                pos += 4 + n
        elif kind == "m":
            for _ in range(op[2]):
                pos = _walk(buf, pos, op[1])
        else:  # "ms"
            pos += -(pos - 4) % 4
            (count,) = _U32.unpack_from(buf, pos)
            pos += 4
            for _ in range(count):
                pos = _walk(buf, pos, op[1])
    return pos


class _Plan:
    __slots__ = ("ops", "top", "nested")

    def __init__(self, cls: type) -> None:
        self.ops = _compile(cls)[0]
        # 8-byte sequences that are direct fields: if none is empty, the size is exact
        self.top = [
            name for name, t in zip(cls.get_fields_and_field_types(), cls.SLOT_TYPES,
                                    strict=True)
            if isinstance(t, d.AbstractSequence) and isinstance(t.value_type, d.BasicType)
            and _SIZES[t.value_type.typename] > 4
        ]
        self.nested = any(_compile_risky(t) for t in cls.SLOT_TYPES)


def _compile_risky(t: Any) -> bool:
    if isinstance(t, d.Array | d.AbstractSequence):
        t = t.value_type
    return isinstance(t, d.NamespacedType) and _compile(_msg_class(t))[1]


_plans: dict[type, _Plan | None] = {}


def _plan(cls: type) -> _Plan | None:
    try:
        return _plans[cls]
    except KeyError:
        pass
    try:
        plan: _Plan | None = _Plan(cls)
        if plan is not None and not plan.top and not plan.nested:
            plan = None  # no 8-byte sequence anywhere: rclpy's size is exact
    except (_UnsupportedError, AttributeError, ImportError, KeyError):
        plan = None
    _plans[cls] = plan
    return plan


def exact_length(msg: Any, data: bytes) -> int | None:
    """Number of bytes of ``data`` (rclpy's CDR of ``msg``, with encapsulation header) that
    hold the message, if that is fewer than ``len(data)``; else None."""
    plan = _plan(type(msg))
    if plan is None or data[:2] != b"\x00\x01":  # only little-endian CDR is walked
        return None
    if not plan.nested:
        for name in plan.top:
            if not len(getattr(msg, name)):
                break
        else:
            return None
    try:
        end = _walk(data, 4, plan.ops)
    except struct.error:
        return None
    return end if end < len(data) else None


def _fixed_end(ops: Ops, pos: int) -> int | None:
    for op in ops:
        if op[0] == "p":
            size, count = op[1], op[2]
            if size > 1:
                pos += -(pos - 4) % size
            pos += size * count
        elif op[0] == "m":
            for _ in range(op[2]):
                end = _fixed_end(op[1], pos)
                if end is None:
                    return None
                pos = end
        else:
            return None
    return pos


@cache
def fixed_length(cls: type) -> int | None:
    """CDR length (with the 4-byte encapsulation header) of every message of type ``cls`` if
    the type has no strings or sequences, else None."""
    try:
        return _fixed_end(_compile(cls)[0], 4)
    except (_UnsupportedError, AttributeError, ImportError, KeyError):
        return None
