"""Steering-angle shaping: a rate limiter then a critically damped second-order smoother.

The command δ_cmd (rad, REP-103: positive turns left) is clipped to ``±delta_max`` and rate
limited to ``±rate_max`` per second, sample by sample; the result u is held over the sample
period and drives δ'' = ω_n² (u - δ) - 2 ω_n δ', discretised exactly (matrix exponential), so
δ, δ' and δ'' stay continuous and the wheel references have a bounded jerk.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from epw_core.errors import EpwError
from epw_core.scenario_file import paper_default
from epw_core.validate import in_range, is_number, positive


class SteeringError(EpwError):
    """A bad steering-shaper parameter or command."""


@dataclass(frozen=True)
class SteeringParams:
    """Limits of the steering shaper (defaults: the paper scenario's ``steering`` section)."""

    rate_max: float = paper_default("steering", "rate_max")  # rad/s
    delta_max: float = paper_default("steering", "delta_max")  # rad
    omega_n: float = paper_default("steering", "omega_n")  # rad/s, smoother bandwidth

    def __post_init__(self) -> None:
        for name, unit in (("rate_max", "rad/s"), ("delta_max", "rad"), ("omega_n", "rad/s")):
            positive(f"steering {name}", getattr(self, name), unit=unit, error=SteeringError)
        if not in_range(self.delta_max, hi=math.pi / 2, hi_open=True):
            raise SteeringError(f"steering delta_max={self.delta_max!r} rad: must be < π/2")


def _transition(omega_n: float, dt: float) -> tuple[float, ...]:
    """Exact ZOH transition of the smoother over dt: (Φ11, Φ12, Φ21, Φ22, Γ1, Γ2)."""
    w = omega_n
    A = np.array([[0.0, 1.0, 0.0], [-w * w, -2 * w, w * w], [0.0, 0.0, 0.0]])
    E = expm(A * dt)
    return tuple(float(E[i, j]) for i, j in ((0, 0), (0, 1), (1, 0), (1, 1), (0, 2), (1, 2)))


class SteeringShaper:
    """Discrete steering shaper; state (δ, δ') at sample k and the held command u."""

    def __init__(self, params: SteeringParams, ts: float) -> None:
        self.p = params
        self.ts = ts
        self._full = _transition(params.omega_n, ts)
        self._half = _transition(params.omega_n, ts / 2)
        self.delta = 0.0
        self.rate = 0.0
        self.u = 0.0

    def accel(self, delta: float, rate: float, u: float) -> float:
        """δ'' (rad/s²) of the smoother."""
        w = self.p.omega_n
        return w * w * (u - delta) - 2 * w * rate

    def command(self, delta_cmd: float) -> float:
        """Rate-limit a new command; it is held over the coming sample period."""
        if not is_number(delta_cmd):
            raise SteeringError(f"steering command {delta_cmd!r}: must be finite")
        dmax = self.p.delta_max
        target = min(max(delta_cmd, -dmax), dmax)
        step = self.p.rate_max * self.ts
        self.u += min(max(target - self.u, -step), step)
        return self.u

    @staticmethod
    def _propagate(phi: tuple[float, ...], d: float, r: float, u: float) -> tuple[float, float]:
        f11, f12, f21, f22, g1, g2 = phi
        return f11 * d + f12 * r + g1 * u, f21 * d + f22 * r + g2 * u

    def midpoint(self) -> tuple[float, float]:
        """(δ, δ') half a period ahead under the held command."""
        return self._propagate(self._half, self.delta, self.rate, self.u)

    def advance(self) -> None:
        """Propagate (δ, δ') one period under the held command."""
        self.delta, self.rate = self._propagate(self._full, self.delta, self.rate, self.u)
