"""Time signals of a scenario: piecewise-linear profiles of simulated time."""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from dataclasses import dataclass

from epw_core.errors import EpwError
from epw_core.validate import is_number


class ProfileError(EpwError):
    """A malformed profile (times not increasing, non-finite values)."""


@dataclass(frozen=True)
class PiecewiseLinear:
    """y(t) through the points ``(t_i, y_i)``; constant before the first and after the last.

    ``times`` strictly increasing (s). An empty profile is 0 everywhere.
    """

    times: tuple[float, ...] = ()
    values: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if len(self.times) != len(self.values):
            raise ProfileError("profile: times and values differ in length")
        for t, y in zip(self.times, self.values):
            if not (is_number(t) and is_number(y)):
                raise ProfileError(f"profile point ({t!r}, {y!r}): must be finite numbers")
        for t0, t1 in zip(self.times, self.times[1:]):
            if not t1 > t0:
                raise ProfileError(f"profile times must increase strictly: {t0} then {t1}")

    @classmethod
    def from_points(cls, points: Sequence[Sequence[float]], scale: float = 1.0) -> PiecewiseLinear:
        """From ``[[t, y], ...]``, values multiplied by ``scale`` (unit conversion)."""
        try:
            pts = [(t, y) for t, y in points]
        except (TypeError, ValueError) as exc:
            raise ProfileError(f"profile points must be [[t, value], ...], got {points!r}") from exc
        for t, y in pts:  # before float() would turn a bool or a string into a number
            if not (is_number(t) and is_number(y)):
                raise ProfileError(f"profile point [{t!r}, {y!r}]: must be finite numbers")
        return cls(tuple(float(t) for t, _ in pts), tuple(float(y) * scale for _, y in pts))

    def __call__(self, t: float) -> float:
        ts = self.times
        if not ts:
            return 0.0
        if t <= ts[0]:
            return self.values[0]
        if t >= ts[-1]:
            return self.values[-1]
        i = bisect.bisect_right(ts, t)
        t0, t1 = ts[i - 1], ts[i]
        y0, y1 = self.values[i - 1], self.values[i]
        return y0 + (y1 - y0) * (t - t0) / (t1 - t0)

    def intervals(self) -> list[tuple[float, float]]:
        """The intervals (s) over which the profile changes, for shading plots."""
        return [
            (t0, t1)
            for t0, t1, y0, y1 in zip(self.times, self.times[1:], self.values, self.values[1:])
            if y0 != y1
        ]
