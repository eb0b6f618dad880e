"""The one validation rule set of the project: numbers, ranges, integers, choices.

One rule everywhere: a *number* is a real number (``int``, ``float`` or a numpy scalar of
either) that is not a ``bool`` and is finite; an *integer* is an integral one (``int``, numpy
integer) that is not a ``bool``.  Each check returns the value in its canonical type
(``float`` / ``int``) or raises ``error`` (an :class:`~epw_msgs_py.errors.EpwError` subclass,
given by the caller) with a message ``"{where}={value!r}: must be {rule}"`` that names the
field, the value and what is allowed.  The predicates (``is_*``, :func:`in_range`) are the same
rule for callers whose message is fixed elsewhere (a contract's rule text, a tested wording).
Pure: no middleware, no numpy.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from numbers import Integral, Real
from typing import Any, TypeGuard, TypeVar

from epw_core.errors import EpwError

E = type[EpwError]
T = TypeVar("T")


def is_real(value: Any) -> bool:
    """True for a real number that is not a bool, NaN and inf included (for callers that
    word "not a number" and "not finite" apart)."""
    return isinstance(value, Real) and not isinstance(value, bool)


def is_number(value: Any) -> bool:
    """True for a finite real number that is not a bool (an int beyond a float's range is
    not: it has no float value)."""
    if type(value) is float:  # the common case first: per-sample callers (0.05 µs, not 0.5)
        return value - value == 0.0
    if not is_real(value):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def is_integer(value: Any) -> TypeGuard[int]:
    """True for an integral number that is not a bool (a float such as 2.0 is not)."""
    return isinstance(value, Integral) and not isinstance(value, bool)


def in_range(value: Any, lo: float | None = None, hi: float | None = None, *,
             lo_open: bool = False, hi_open: bool = False) -> bool:
    """True for a number (:func:`is_number`) within [lo, hi] (an end is open if ``*_open``),
    for callers whose message is their own."""
    if not is_number(value):
        return False
    if lo is not None and (value < lo or (lo_open and value == lo)):
        return False
    return hi is None or not (value > hi or (hi_open and value == hi))


def _fail(where: str, value: Any, rule: str, error: E) -> EpwError:
    return error(f"{where}={value!r}: must be {rule}")


def number(where: str, value: Any, *, lo: float | None = None, hi: float | None = None,
           lo_open: bool = False, hi_open: bool = False, unit: str = "",
           error: E = EpwError) -> float:
    """``value`` as a float, finite and within [lo, hi] (an end is open if ``*_open``)."""
    if not in_range(value, lo, hi, lo_open=lo_open, hi_open=hi_open):
        rule = "a finite number" + _range_text(lo, hi, lo_open, hi_open, unit)
        raise _fail(where, value, rule, error)
    return float(value)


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
    """``value`` if it is one of ``allowed`` (``True`` is not ``1``)."""
    options = tuple(allowed)
    if not any(value == o and isinstance(value, bool) == isinstance(o, bool) for o in options):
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
    return f" ({unit})" if unit else ""
