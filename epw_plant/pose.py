"""Planar pose of a differential drive: x, y (m) and heading θ (rad), REP-103 (x forward,
y left, θ counter-clockwise) from the two wheel rim speeds.

    v = (S_r' + S_l') / 2,    θ' = (S_r' - S_l') / L,    x' = v cos θ,    y' = v sin θ

(no wheel slip). ``inv_track`` is 1/L (1/m), L the track width between the driving wheels.
"""

from __future__ import annotations

from epw_core.arrays import F


def twist(v_r: F, v_l: F, inv_track: float) -> tuple[F, F]:
    """Forward speed (m/s) and yaw rate (rad/s) from the wheel speeds ``v`` (m/s); floats or
    numpy arrays."""
    return 0.5 * (v_r + v_l), (v_r - v_l) * inv_track
