"""The chassis: Lagrange mechanics of the two driving wheels on a grade, eq. (10), and its power
terms.

Coordinates are the wheel rim displacements S_r, S_l (m); each wheel is driven by its motor
through the gear σ, so the rotor speed is Ω = S'/(σ R) and the motor's Cem acts on the wheel.
Eq. (10) with the parking brakes' rim forces f (N) referred to the motor shaft::

    (1/R) Je S'' + (1/R) Ce S' = Cem + T + σ R f,     T = -σ m g R sin ψ

Je = [[a, b], [b, a]] (both scaled by the plant's inertia scale, the robustness test of
section 4.2), Ce = c I, m = M/2 + m_w the mass per driving wheel the slope acts on, tan ψ the
grade. The chassis knows nothing of the motors' electrics: it takes the two torques. Power
balance at every instant: the motors' air-gap power = friction_power + gravity_power +
brake_power + d/dt kinetic_energy.

Every function but :func:`wheel_accelerations` (whose brake branch needs float forces) is
plain arithmetic, so it takes floats or numpy arrays of samples alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from epw_core.arrays import F
from epw_plant.params import EPWParams


@dataclass(frozen=True, slots=True)
class Chassis:
    """The constants of the chassis mechanics (SI), precomputed once by :meth:`from_params`."""

    R: float  # wheel radius (m)
    gear_ratio: float  # σ (wheel / motor)
    gear_radius: float  # σ R: rim travel per rotor radian (m/rad)
    a: float  # diagonal of Je, inertia-scaled
    b: float  # off-diagonal of Je, inertia-scaled
    c: float  # Ce, viscous (gear, rotor and wheel friction referred as in eq. 10)
    inv_a: float  # a / det Je: the diagonal of Je^-1
    inv_b: float  # b / det Je: minus the off-diagonal of Je^-1
    slope_torque: float  # T per sin ψ at the motor shaft, -σ m g R (N*m)
    weight: float  # m g: the force per wheel the slope acts on, per sin ψ (N)
    friction: float  # friction power per speed², c / (σ R²) (W*s²/m²)
    energy_scale: float  # σ R²: kinetic energy = ½ S'ᵀ Je S' / energy_scale
    J_a: float  # rotor inertia (kg*m^2), for the gearbox torque
    f_v: float  # rotor viscous friction (N*m*s/rad), for the gearbox torque
    inv_track: float  # 1 / L: yaw rate per wheel speed difference (1/m)

    @classmethod
    def from_params(cls, p: EPWParams, inertia_scale: float = 1.0) -> Chassis:
        """The chassis of Table 1 with Je scaled by ``inertia_scale``."""
        a = inertia_scale * p.a
        b = inertia_scale * p.b
        det = a * a - b * b
        return cls(
            R=p.R,
            gear_ratio=p.gear_ratio,
            gear_radius=p.gear_ratio * p.R,
            a=a,
            b=b,
            c=p.c,
            inv_a=a / det,
            inv_b=b / det,
            slope_torque=-p.gear_ratio * p.grade_force_mass * p.g * p.R,
            weight=p.grade_force_mass * p.g,
            friction=p.c / (p.gear_ratio * p.R * p.R),
            energy_scale=p.gear_ratio * p.R**2,
            J_a=p.J_a,
            f_v=p.f_v,
            inv_track=1.0 / p.L,
        )


def slope_sine(grade: F) -> F:
    """sin ψ of a grade tan ψ (float or numpy array)."""
    if isinstance(grade, np.ndarray):
        return grade / np.sqrt(1.0 + grade * grade)
    return grade / math.sqrt(1.0 + grade * grade)  # type: ignore[operator]


def wheel_accelerations(ch: Chassis, cem_r: float, cem_l: float, v_r: float, v_l: float,
                        sin_psi: float, f_r: float = 0.0, f_l: float = 0.0
                        ) -> tuple[float, float]:
    """``(S_r'', S_l'')`` (m/s²) under the motor torques ``cem`` (N*m), at wheel speeds ``v``
    (m/s), on the slope ``sin_psi``, with the brakes' rim forces ``f`` (N)."""
    t_slope = ch.slope_torque * sin_psi
    R = ch.R
    c = ch.c
    if f_r or f_l:  # (a branch, so an unbraked step is the same arithmetic as without brakes)
        g = ch.gear_radius
        q_r = R * (cem_r + t_slope + g * f_r) - c * v_r
        q_l = R * (cem_l + t_slope + g * f_l) - c * v_l
    else:
        q_r = R * (cem_r + t_slope) - c * v_r
        q_l = R * (cem_l + t_slope) - c * v_l
    ia = ch.inv_a
    ib = ch.inv_b
    return ia * q_r - ib * q_l, ia * q_l - ib * q_r


def gearbox_torque(ch: Chassis, cem: F, v: F, accel: F) -> F:
    """Torque the gearbox applies on a wheel, C_F = (Cem - J_a Ω' - f_v Ω)/σ (N*m), from the
    motor torque ``cem`` (N*m), the wheel's speed ``v`` (m/s) and acceleration (m/s²)."""
    g = ch.gear_radius
    return (cem - ch.J_a * accel / g - ch.f_v * v / g) / ch.gear_ratio


def friction_power(ch: Chassis, v_r: F, v_l: F) -> F:
    """Power lost to viscous friction of both drives (W) at wheel speeds ``v`` (m/s)."""
    return ch.friction * (v_r * v_r + v_l * v_l)


def gravity_power(ch: Chassis, sin_psi: F, v_r: F, v_l: F) -> F:
    """Power raised against the slope (W) at wheel speeds ``v`` (m/s) on ``sin_psi``."""
    return ch.weight * sin_psi * (v_r + v_l)


def brake_power(f_r: F, f_l: F, v_r: F, v_l: F) -> F:
    """Power the brakes absorb (W) from their rim forces ``f`` (N) at wheel speeds (m/s)."""
    return -(f_r * v_r + f_l * v_l)


def kinetic_energy(ch: Chassis, v_r: F, v_l: F) -> F:
    """Kinetic energy of chair, wheels and rotors (J), ½ S'ᵀ Je S' / (σ R²)."""
    return 0.5 * (ch.a * (v_r * v_r + v_l * v_l) + 2 * ch.b * v_r * v_l) / ch.energy_scale
