"""The wheelchair + two PMSM model: eq. (10)/(11) with the corrections of NOTES.md.

State ``x`` (paper order, SI): ``[S_r, dS_r, S_l, dS_l, i_d_r, i_d_l, i_q_r, i_q_l]``
(wheel displacements m, wheel speeds m/s, d-q currents A). Input ``u``:
``[v_d_r, v_d_l, v_q_r, v_q_l]`` (V). The grade tan(ψ) is an exogenous function of time.

Mechanics (eq. 10): ``(1/R) Je S'' + (1/R) Ce S' = Cem + T`` with Je scaled by the plant's
``inertia_scale`` (both a and b; the robustness test of section 4.2), ``Ω = S'/(σ R)``.
Electrics (eq. 3, power-invariant d-q so input power is v_d i_d + v_q i_q):
``L_d i_d' = -R_s i_d + P Ω L_q i_q + v_d``, ``L_q i_q' = -R_s i_q - P Ω (L_d i_d + φ_f) + v_q``,
``Cem = P ((L_d - L_q) i_d i_q + φ_f i_q)``.
Pose (REP-103, x forward, y left): ``v = (S_r' + S_l')/2``, yaw rate ``(S_r' - S_l')/L``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property

from epw_msgs_py.validate import positive
from epw_plant.params import EPWParams, ParameterError
from epw_plant.signals import PiecewiseLinear

N_STATE = 8
N_POSE = 3  # x (m), y (m), heading θ (rad)
STATE_NAMES = ("S_r", "dS_r", "S_l", "dS_l", "i_d_r", "i_d_l", "i_q_r", "i_q_l")
_ZERO_U = (0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class PlantModel:
    """The plant: Table 1, the inertia scale of the robustness test and the road grade."""

    params: EPWParams = field(default_factory=EPWParams)
    inertia_scale: float = 1.0
    grade: Callable[[float], float] = field(default_factory=PiecewiseLinear)

    def __post_init__(self) -> None:
        positive("inertia_scale", self.inertia_scale, error=ParameterError)

    @cached_property
    def consts(self) -> tuple[float, ...]:
        """Constants of the right-hand side, unpacked once per evaluation (speed)."""
        p = self.params
        a = self.inertia_scale * p.a
        b = self.inertia_scale * p.b
        det = a * a - b * b
        sr = p.gear_ratio * p.R
        return (
            p.R,
            a / det,
            b / det,
            p.c,
            p.P * (p.L_d - p.L_q),
            p.P * p.phi_f,
            p.P / sr,  # P Ω per wheel speed
            p.R_s,
            p.L_d,
            p.L_q,
            1.0 / p.L_d,
            1.0 / p.L_q,
            p.phi_f,
            -p.gear_ratio * p.grade_force_mass * p.g * p.R,  # T per sin(ψ)
            p.c / (p.gear_ratio * p.R * p.R),  # friction loss per speed^2
            p.grade_force_mass * p.g,  # gravity force per wheel per sin(ψ)
            1.0 / p.L,
            p.gear_ratio * p.R,  # motor-side torque per rim force (brake)
        )


def rates(t: float, y: Sequence[float], u: Sequence[float], m: PlantModel,
          f_brake: tuple[float, float] = (0.0, 0.0)) -> tuple[float, ...]:
    """Right-hand side of state + pose, and the powers of the energy audit.

    ``y`` = 8 states + pose (x, y, θ) (further entries are ignored); ``f_brake``: the parking
    brakes' forces on the right and left wheel (N, along the travel). Returns 11 derivatives
    then ``(p_in, p_copper, p_friction, p_gravity, p_brake)`` in W (gravity: power raised
    against the slope; brake: power the brakes absorb).
    """
    return rhs(t, y[1], y[3], y[4], y[5], y[6], y[7], y[10], u, m, *f_brake)


def rhs(
    t: float,
    v_r: float,
    v_l: float,
    i_dr: float,
    i_dl: float,
    i_qr: float,
    i_ql: float,
    th: float,
    u: Sequence[float],
    m: PlantModel,
    f_r: float = 0.0,
    f_l: float = 0.0,
) -> tuple[float, ...]:
    """``rates`` from the only states it depends on: wheel speeds (m/s), currents (A), θ, and
    the brake forces ``f_r``, ``f_l`` (N)."""
    (R, ia, ib, c, p_sal, p_phi, p_om, R_s, L_d, L_q, iL_d, iL_q, phi_f, t_sin, k_fr, f_g,
     i_track, g_rim) = m.consts
    v_dr, v_dl, v_qr, v_ql = u
    grade = m.grade(t)
    sin_psi = grade / math.sqrt(1.0 + grade * grade)
    torque_slope = t_sin * sin_psi
    cem_r = (p_sal * i_dr + p_phi) * i_qr
    cem_l = (p_sal * i_dl + p_phi) * i_ql
    if f_r or f_l:  # (a branch, so an unbraked step is the same arithmetic as ever)
        rhs_r = R * (cem_r + torque_slope + g_rim * f_r) - c * v_r
        rhs_l = R * (cem_l + torque_slope + g_rim * f_l) - c * v_l
    else:
        rhs_r = R * (cem_r + torque_slope) - c * v_r
        rhs_l = R * (cem_l + torque_slope) - c * v_l
    pw_r = p_om * v_r  # electrical speed P Ω (rad/s)
    pw_l = p_om * v_l
    v = 0.5 * (v_r + v_l)
    return (
        v_r,
        ia * rhs_r - ib * rhs_l,
        v_l,
        ia * rhs_l - ib * rhs_r,
        (-R_s * i_dr + pw_r * L_q * i_qr + v_dr) * iL_d,
        (-R_s * i_dl + pw_l * L_q * i_ql + v_dl) * iL_d,
        (-R_s * i_qr - pw_r * (L_d * i_dr + phi_f) + v_qr) * iL_q,
        (-R_s * i_ql - pw_l * (L_d * i_dl + phi_f) + v_ql) * iL_q,
        v * math.cos(th),
        v * math.sin(th),
        (v_r - v_l) * i_track,
        v_dr * i_dr + v_qr * i_qr + v_dl * i_dl + v_ql * i_ql,
        R_s * (i_dr * i_dr + i_qr * i_qr + i_dl * i_dl + i_ql * i_ql),
        k_fr * (v_r * v_r + v_l * v_l),
        f_g * sin_psi * (v_r + v_l),
        -(f_r * v_r + f_l * v_l),
    )


def dynamics(t: float, x: Sequence[float], u: Sequence[float], m: PlantModel) -> list[float]:
    """``f(t, x, u, params) -> dx`` of the 8-state model (no pose, no audit)."""
    return list(rates(t, (*x, 0.0, 0.0, 0.0), u, m)[:N_STATE])


def electromagnetic_torque(p: EPWParams, i_d: float, i_q: float) -> float:
    """Cem (N*m), eq. (2) without the 3/2 factor (power-invariant transform)."""
    return p.P * ((p.L_d - p.L_q) * i_d * i_q + p.phi_f * i_q)


def kinetic_energy(m: PlantModel, x: Sequence[float]) -> float:
    """Kinetic energy (J) of chair, wheels and rotors: ½ S'ᵀ Je S' / (σ R²)."""
    p = m.params
    a = m.inertia_scale * p.a
    b = m.inertia_scale * p.b
    v_r, v_l = x[1], x[3]
    return 0.5 * (a * (v_r * v_r + v_l * v_l) + 2 * b * v_r * v_l) / (p.gear_ratio * p.R**2)


def magnetic_energy(p: EPWParams, x: Sequence[float]) -> float:
    """Energy (J) stored in the d-q inductances of both motors."""
    i_dr, i_dl, i_qr, i_ql = x[4:8]
    return 0.5 * (p.L_d * (i_dr**2 + i_dl**2) + p.L_q * (i_qr**2 + i_ql**2))


def wheel_torques(t: float, x: Sequence[float], m: PlantModel) -> tuple[float, float]:
    """Torque the gearbox applies on each wheel, C_F = (Cem - J_a Ω' - f_v Ω)/σ (N*m)."""
    p = m.params
    d = rates(t, (*x[:N_STATE], 0.0, 0.0, 0.0), _ZERO_U, m)  # S'' does not depend on u
    sr = p.gear_ratio * p.R
    out = []
    for speed, accel, i_d, i_q in ((x[1], d[1], x[4], x[6]), (x[3], d[3], x[5], x[7])):
        cem = electromagnetic_torque(p, i_d, i_q)
        out.append((cem - p.J_a * accel / sr - p.f_v * speed / sr) / p.gear_ratio)
    return out[0], out[1]
