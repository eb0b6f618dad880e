"""Electronic differential: per-wheel references from the centre profile and the steering.

Corrected geometry (docs/model.md): with turn radius r = l / tan δ (l the chair length) the yaw rate
is ω = v tan δ / l and the wheels, a track width L apart, run at v ± (L/2) ω, i.e.
w_outer,inner = w_V (1 ± (L/2) tan δ / l). REP-103: δ > 0 turns left, so the right wheel is
the outer one. The reference heading θ = ∫ω dt is integrated with Simpson's rule, so the wheel
positions S = s ± (L/2) θ stay consistent with their velocities.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from epw_trajectory.quintic import CentreProfile
from epw_trajectory.steering import SteeringParams, SteeringShaper


class WheelReference(NamedTuple):
    """Reference of both wheels at one instant: (right, left) pairs in m, m/s, m/s²."""

    t: float
    position: tuple[float, float]
    velocity: tuple[float, float]
    acceleration: tuple[float, float]


Ref = tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
"""A reference in wheel angles, as on the wire: (positions rad, speeds rad/s, rad/s²)."""


def reference_angles(ref: WheelReference, wheel_radius: float) -> Ref:
    """A metric wheel reference as wheel angles (rad, rad/s, rad/s²), as on the wire."""
    R = wheel_radius
    return (
        (ref.position[0] / R, ref.position[1] / R),
        (ref.velocity[0] / R, ref.velocity[1] / R),
        (ref.acceleration[0] / R, ref.acceleration[1] / R),
    )


def yaw_rate(v: float, a: float, delta: float, delta_rate: float, l: float) -> tuple[float, float]:
    """(ω rad/s, ω' rad/s²) of a chair of length l at speed v, acceleration a, steering δ."""
    tan_d = math.tan(delta)
    sec2 = 1.0 + tan_d * tan_d
    return v * tan_d / l, (a * tan_d + v * sec2 * delta_rate) / l


class ReferenceGenerator:
    """Sample-by-sample wheel references; ``step(δ_cmd)`` returns the samples at k and k+1."""

    def __init__(
        self,
        profile: CentreProfile,
        steering: SteeringParams,
        track_width: float,
        length: float,
        ts: float,
    ) -> None:
        self.profile = profile
        self.shaper = SteeringShaper(steering, ts)
        self.half_track = 0.5 * track_width
        self.length = length
        self.ts = ts
        self.k = 0
        self.theta = 0.0
        self._omega_now = 0.0
        self._current = self._sample(0.0, 0.0, 0.0, 0.0)

    def _omega(
        self, t: float, delta: float, rate: float
    ) -> tuple[float, float, float, float, float]:
        s, v, a, _ = self.profile.sample(t)
        w, dw = yaw_rate(v, a, delta, rate, self.length)
        return s, v, a, w, dw

    def _sample(self, t: float, theta: float, delta: float, rate: float) -> WheelReference:
        s, v, a, w, dw = self._omega(t, delta, rate)
        self._omega_now = w
        h = self.half_track
        return WheelReference(
            t, (s + h * theta, s - h * theta), (v + h * w, v - h * w), (a + h * dw, a - h * dw)
        )

    @property
    def current(self) -> WheelReference:
        """The reference at the present sample k."""
        return self._current

    @property
    def delta(self) -> float:
        """Applied (shaped) steering angle at sample k (rad)."""
        return self.shaper.delta

    @property
    def delta_rate(self) -> float:
        """Rate of the applied steering angle at sample k (rad/s)."""
        return self.shaper.rate

    def step(self, delta_cmd: float) -> tuple[WheelReference, WheelReference]:
        """Take the steering command of sample k; return the references at k and k+1."""
        sh = self.shaper
        ts = self.ts
        t0 = self.k * ts
        t1 = (self.k + 1) * ts
        sh.command(delta_cmd)
        w0 = self._omega_now  # yaw rate at t_k does not depend on the new command
        d_mid, r_mid = sh.midpoint()
        w_mid = self._omega(t0 + 0.5 * ts, d_mid, r_mid)[3]
        sh.advance()
        s, v, a, w1, dw1 = self._omega(t1, sh.delta, sh.rate)
        self.theta += ts / 6.0 * (w0 + 4.0 * w_mid + w1)
        self._omega_now = w1
        h = self.half_track
        th = self.theta
        now = self._current
        self._current = WheelReference(
            t1, (s + h * th, s - h * th), (v + h * w1, v - h * w1), (a + h * dw1, a - h * dw1)
        )
        self.k += 1
        return now, self._current
