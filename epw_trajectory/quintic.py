"""Multi-phase quintic reference of the chair's centre (section 4, corrected in docs/model.md).

Three phases: accelerate from rest to ``cruise_speed``, cruise, decelerate to rest at
``distance`` after ``duration``. Each transition is the quintic polynomial that meets position,
velocity and acceleration at both of its ends (so all three are continuous everywhere; the
jerk steps at the junctions). With the transition position set to v·t_a/2 (the symmetric
blend) the phase duration follows from the three numbers: ``t_a = duration - distance / v``.
For the paper's 17.8 m, 11.5 s and 2.3 m/s: t_a = 3.761 s, peak acceleration 0.917 m/s².
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from epw_core.errors import EpwError
from epw_core.scenario_file import paper_default
from epw_core.validate import in_range, positive


class TrajectoryError(EpwError):
    """An infeasible or malformed trajectory specification."""


@dataclass(frozen=True)
class Quintic:
    """s(τ) = Σ c_i τ^i on τ = (t - t0) / T, τ ∈ [0, 1]; derivatives in physical time."""

    t0: float
    T: float
    c: tuple[float, float, float, float, float, float]

    @classmethod
    def through(cls, t0: float, T: float, start: tuple[float, float, float],
                end: tuple[float, float, float]) -> Quintic:
        """The quintic meeting (position, velocity, acceleration) at t0 and t0 + T."""
        s0, v0, a0 = start
        s1, v1, a1 = end
        # boundary conditions in normalised time: derivatives scale with T, T²
        A = np.array([
            [1, 0, 0, 0, 0, 0],
            [0, 1, 0, 0, 0, 0],
            [0, 0, 2, 0, 0, 0],
            [1, 1, 1, 1, 1, 1],
            [0, 1, 2, 3, 4, 5],
            [0, 0, 2, 6, 12, 20],
        ], dtype=float)
        rhs = np.array([s0, v0 * T, a0 * T * T, s1, v1 * T, a1 * T * T])
        coef = np.linalg.solve(A, rhs)
        return cls(t0, T, tuple(float(v) for v in coef))  # type: ignore[arg-type]

    def sample(self, t: float) -> tuple[float, float, float, float]:
        """(position m, velocity m/s, acceleration m/s², jerk m/s³) at time t (in the phase)."""
        T = self.T
        x = (t - self.t0) / T
        c0, c1, c2, c3, c4, c5 = self.c
        s = c0 + x * (c1 + x * (c2 + x * (c3 + x * (c4 + x * c5))))
        ds = c1 + x * (2 * c2 + x * (3 * c3 + x * (4 * c4 + x * 5 * c5)))
        dds = 2 * c2 + x * (6 * c3 + x * (12 * c4 + x * 20 * c5))
        ddds = 6 * c3 + x * (24 * c4 + x * 60 * c5)
        return s, ds / T, dds / (T * T), ddds / (T * T * T)


@dataclass(frozen=True)
class CentreProfile:
    """Rest-to-rest accelerate / cruise / decelerate profile of the chair's centre.

    Defaults: the paper scenario's ``trajectory`` section.
    """

    distance: float = paper_default("trajectory", "distance")  # m
    duration: float = paper_default("trajectory", "duration")  # s
    cruise_speed: float = paper_default("trajectory", "cruise_speed")  # m/s

    def __post_init__(self) -> None:
        D, T, v = self.distance, self.duration, self.cruise_speed
        for name, val, unit in (("distance", D, "m"), ("duration", T, "s"),
                                ("cruise_speed", v, "m/s")):
            positive(f"trajectory {name}", val, unit=unit, error=TrajectoryError)
        if not in_range(v, D / T, 2 * D / T, lo_open=True, hi_open=True):
            raise TrajectoryError(
                f"trajectory cruise_speed={v!r} m/s: must lie in ({D / T:.4g}, {2 * D / T:.4g})"
                f" m/s to cover distance={D} m in duration={T} s with a cruise phase"
            )

    @property
    def t_accel(self) -> float:
        """Duration of the acceleration (and deceleration) phase (s)."""
        return self.duration - self.distance / self.cruise_speed

    @cached_property
    def phases(self) -> tuple[Quintic, Quintic]:
        """The acceleration and deceleration quintics."""
        ta, v, D, T = self.t_accel, self.cruise_speed, self.distance, self.duration
        up = Quintic.through(0.0, ta, (0.0, 0.0, 0.0), (0.5 * v * ta, v, 0.0))
        down = Quintic.through(T - ta, ta, (D - 0.5 * v * ta, v, 0.0), (D, 0.0, 0.0))
        return up, down

    def sample(self, t: float) -> tuple[float, float, float, float]:
        """(s, v, a, jerk) of the centre at time t (s); rest before 0 and after ``duration``."""
        up, down = self.phases
        ta, v, T = self.t_accel, self.cruise_speed, self.duration
        if t <= 0.0:
            return 0.0, 0.0, 0.0, 0.0
        if t < ta:
            return up.sample(t)
        if t <= T - ta:
            return 0.5 * v * ta + v * (t - ta), v, 0.0, 0.0
        if t < T:
            return down.sample(t)
        return self.distance, 0.0, 0.0, 0.0
