"""Lengths by a type's structure: where a message ends (:func:`message_end`), a type's fixed
length, and :func:`serialize` cut to the message's own bytes."""

from __future__ import annotations

import struct
from functools import cache
from typing import Any

from rclpy.serialization import serialize_message
from rosidl_parser import definition as d

from epw_core.errors import EpwError
from epw_msgs_py import convert as cv
from epw_msgs_py.codec.cdr import _U32, CdrError, _kind, _pad
from epw_msgs_py.codec.read import _truncated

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
def _compile(cls: Any) -> tuple[Ops, bool]:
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
def _ops(cls: Any) -> Ops | None:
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
def _plan(cls: Any) -> tuple[Ops, tuple[str, ...]] | None:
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
    cls: Any = type(msg)
    plan = _plan(cls)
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
def fixed_length(cls: Any) -> int | None:
    """CDR length (with the 4-byte encapsulation header) of every message of type ``cls`` if
    the type has no strings or sequences, else None."""
    ops = _ops(cls)
    try:
        return None if ops is None else _walk(b"", 4, ops, _U32[1])  # reads no count
    except struct.error:  # it had to read one
        return None
