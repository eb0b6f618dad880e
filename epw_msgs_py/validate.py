"""The one validation rule set of the project: numbers, ranges, integers, choices.

One rule everywhere: a *number* is an ``int`` or ``float`` that is not a ``bool`` and is
finite; an *integer* is an ``int`` that is not a ``bool``.  Each check returns the value in its
canonical type (``float`` / ``int``) or raises ``error`` (an :class:`~epw_msgs_py.errors.EpwError`
subclass, given by the caller) with a message ``"{where}={value!r}: must be {rule}"`` that names
the field, the value and what is allowed.  Pure: no middleware, no numpy.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any, TypeVar

from epw_msgs_py.errors import EpwError

E = type[EpwError]
T = TypeVar("T")


def is_number(value: Any) -> bool:
    """True for a finite int or float that is not a bool."""
    return (not isinstance(value, bool) and isinstance(value, (int, float))
            and math.isfinite(value))


def is_integer(value: Any) -> bool:
    """True for an int that is not a bool."""
    return isinstance(value, int) and not isinstance(value, bool)


def _fail(where: str, value: Any, rule: str, error: E) -> EpwError:
    return error(f"{where}={value!r}: must be {rule}")


def number(where: str, value: Any, *, lo: float | None = None, hi: float | None = None,
           lo_open: bool = False, hi_open: bool = False, unit: str = "",
           error: E = EpwError) -> float:
    """``value`` as a float, finite and within [lo, hi] (an end is open if ``*_open``)."""
    rule = "a finite number" + _range_text(lo, hi, lo_open, hi_open, unit)
    if not is_number(value):
        raise _fail(where, value, rule, error)
    v = float(value)
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise _fail(where, value, rule, error)
    if hi is not None and (v > hi or (hi_open and v == hi)):
        raise _fail(where, value, rule, error)
    return v


def positive(where: str, value: Any, *, unit: str = "", error: E = EpwError) -> float:
    """A finite number > 0."""
    return number(where, value, lo=0.0, lo_open=True, unit=unit, error=error)


def non_negative(where: str, value: Any, *, unit: str = "", error: E = EpwError) -> float:
    """A finite number >= 0."""
    return number(where, value, lo=0.0, unit=unit, error=error)


def integer(where: str, value: Any, *, lo: int | None = None, hi: int | None = None,
            error: E = EpwError) -> int:
    """``value`` as an int within [lo, hi]; a bool or a float is refused."""
    rule = "an integer" + _range_text(lo, hi, False, False, "")
    if not is_integer(value):
        raise _fail(where, value, rule, error)
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise _fail(where, value, rule, error)
    return int(value)


def choice(where: str, value: Any, allowed: Iterable[T], *, error: E = EpwError) -> T:
    """``value`` if it is one of ``allowed``."""
    options = tuple(allowed)
    if value not in options:
        raise _fail(where, value, "one of " + ", ".join(map(str, options)), error)
    return value


def _range_text(lo: float | None, hi: float | None, lo_open: bool, hi_open: bool,
                unit: str) -> str:
    u = f" {unit}" if unit else ""
    if lo is not None and hi is not None:
        return f" in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}{u}"
    if lo is not None:
        return f" {'>' if lo_open else '>='} {lo:g}{u}"
    if hi is not None:
        return f" {'<' if hi_open else '<='} {hi:g}{u}"
    return u
