"""A small YAML emitter in the block style yaml-cpp (and so rosbag2) writes.

Maps indent their children two columns past the key, sequences put ``- `` two columns past
their key, empty sequences are ``[]`` on their own line, ``None`` is ``~`` and strings are plain
when unambiguous, else double-quoted.  Only dict / list / str / int / bool / None are supported.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence

_PLAIN = re.compile(r"^[A-Za-z_/][A-Za-z0-9_/.\-]*$")
_RESERVED = frozenset(
    "true false yes no on off null y n ~".split()
)


def scalar(value: object) -> str:
    """One scalar as yaml-cpp would emit it."""
    if value is None:
        return "~"
    if value is True:
        return "true"
    if value is False:
        return "false"
    if isinstance(value, int):
        return str(int(value))
    if isinstance(value, str):
        if _PLAIN.match(value) and value.lower() not in _RESERVED:
            return value
        return json.dumps(value, ensure_ascii=False)
    raise TypeError(f"cannot emit {type(value).__name__} as YAML")


def _is_seq(value: object) -> bool:
    return isinstance(value, Sequence) and not isinstance(value, str | bytes)


def _empty_or_scalar(value: object) -> str:
    if isinstance(value, Mapping):
        return "{}"
    if _is_seq(value):
        return "[]"
    return scalar(value)


def _emit(value: object, col: int, lines: list[str], prefix: str) -> None:
    """Emit ``value`` whose first line starts with ``prefix`` (already indented) at ``col``."""
    pad = " " * col
    if isinstance(value, Mapping):
        if not value:
            lines.append(prefix + "{}")
            return
        first = True
        for key, item in value.items():
            head = (prefix if first else pad) + scalar(str(key)) + ":"
            first = False
            if isinstance(item, Mapping) and item:
                lines.append(head)
                _emit(item, col + 2, lines, " " * (col + 2))
            elif _is_seq(item):
                lines.append(head)
                if item:
                    _emit(item, col + 2, lines, " " * (col + 2))
                else:
                    lines.append(" " * (col + 2) + "[]")
            else:
                lines.append(head + " " + _empty_or_scalar(item))
        return
    if _is_seq(value):
        if not value:
            lines.append(prefix + "[]")
            return
        for i, item in enumerate(value):
            head = (prefix if i == 0 else pad) + "- "
            if (isinstance(item, Mapping) or _is_seq(item)) and item:
                _emit(item, col + 2, lines, head)
            else:
                lines.append(head + _empty_or_scalar(item))
        return
    lines.append(prefix + scalar(value))


def dump(value: object) -> str:
    """The document for ``value`` without a trailing newline (as ``YAML::Dump``)."""
    lines: list[str] = []
    _emit(value, 0, lines, "")
    return "\n".join(lines)
