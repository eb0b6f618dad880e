"""The wheelchair + two PMSM model, composed of its physical parts: eq. (10)/(11) with the
corrections of docs/model.md.

State ``x`` (paper order, SI): ``[S_r, dS_r, S_l, dS_l, i_d_r, i_d_l, i_q_r, i_q_l]``
(wheel displacements m, wheel speeds m/s, d-q currents A). Input ``u``:
``[v_d_r, v_d_l, v_q_r, v_q_l]`` (V). The grade tan(ψ) is an exogenous function of time.

The parts, as gym-electric-motor composes a motor and its load: two :mod:`~epw_plant.pmsm`
motors (the electrical ODE, Cem), the :mod:`~epw_plant.chassis` mechanics (the wheel
accelerations from both torques, friction, gravity, brakes) and the :mod:`~epw_plant.pose`
kinematics. They meet through the gear: the motor's electrical speed is ω_e = P S'/(σ R), its
Cem drives the chassis. :func:`dynamics` composes them into the model ``f(t, x, u, params) ->
dx`` and :func:`power_terms` into the energy audit's powers.

:func:`rates` (state + pose + powers, what the plant's RK4 integrates) is the same composition
fused into one function over constants gathered once from the parts: in CPython every call of
a part costs about as much as the arithmetic it does (the parts called at each RK4 stage made
the plant step 25-40 % slower). ``tests/test_model_parts.py`` holds it bit-equal to
:func:`dynamics`, :func:`~epw_plant.pose.pose_rates` and :func:`power_terms`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property

from epw_core.signals import PiecewiseLinear
from epw_core.validate import positive
from epw_plant.chassis import (
    Chassis,
    gearbox_torque,
    kinetic_energy,
    slope_sine,
    wheel_accelerations,
)
from epw_plant.params import EPWParams, ParameterError
from epw_plant.pmsm import PMSM, current_rates, magnetic_energy, torque

N_STATE = 8
N_POSE = 3  # x (m), y (m), heading θ (rad)
STATE_NAMES = ("S_r", "dS_r", "S_l", "dS_l", "i_d_r", "i_d_l", "i_q_r", "i_q_l")

BrakeForce = Callable[[float, float, float, float], tuple[float, float]]
"""(S_r, S_r', S_l, S_l') -> brake forces (N) on the wheels (see drive.ParkingBrake.force)."""


@dataclass(frozen=True)
class PlantModel:
    """The plant: Table 1, the inertia scale of the robustness test and the road grade."""

    params: EPWParams = field(default_factory=EPWParams)
    inertia_scale: float = 1.0
    grade: Callable[[float], float] = field(default_factory=PiecewiseLinear)

    def __post_init__(self) -> None:
        positive("inertia_scale", self.inertia_scale, error=ParameterError)

    @cached_property
    def motor(self) -> PMSM:
        """Each drive's motor (both alike)."""
        return PMSM.from_params(self.params)

    @cached_property
    def chassis(self) -> Chassis:
        """The chassis, Je scaled by ``inertia_scale``."""
        return Chassis.from_params(self.params, self.inertia_scale)

    @cached_property
    def w_per_speed(self) -> float:
        """The gear coupling: electrical speed P Ω per wheel rim speed, P/(σ R) (rad/m)."""
        p = self.params
        return p.P / (p.gear_ratio * p.R)

    @cached_property
    def consts(self) -> tuple[float, ...]:
        """The parts' constants :func:`stage_rates` reads, in its order (one unpack a call)."""
        mo = self.motor
        ch = self.chassis
        return (mo.R_s, mo.L_d, mo.L_q, mo.phi_f, mo.inv_L_d, mo.inv_L_q, mo.k_rel, mo.k_pm,
                self.w_per_speed, ch.R, ch.c, ch.inv_a, ch.inv_b, ch.slope_torque,
                ch.gear_radius, ch.friction, ch.weight, ch.inv_track)


def dynamics(t: float, x: Sequence[float], u: Sequence[float], m: PlantModel,
             f_brake: tuple[float, float] = (0.0, 0.0)) -> list[float]:
    """``f(t, x, u, params) -> dx`` of the 8-state model: the two motors and the chassis
    composed, with the parking brakes' rim forces ``f_brake`` (N, right and left)."""
    mot = m.motor
    ch = m.chassis
    v_r, v_l, i_dr, i_dl, i_qr, i_ql = x[1], x[3], x[4], x[5], x[6], x[7]
    v_dr, v_dl, v_qr, v_ql = u
    a_r, a_l = wheel_accelerations(ch, torque(mot, i_dr, i_qr), torque(mot, i_dl, i_ql), v_r,
                                   v_l, slope_sine(m.grade(t)), *f_brake)
    k = m.w_per_speed
    did_r, diq_r = current_rates(mot, i_dr, i_qr, k * v_r, v_dr, v_qr)
    did_l, diq_l = current_rates(mot, i_dl, i_ql, k * v_l, v_dl, v_ql)
    return [v_r, a_r, v_l, a_l, did_r, did_l, diq_r, diq_l]


def rates(t: float, y: Sequence[float], u: Sequence[float], m: PlantModel,
          brake: BrakeForce | None = None) -> tuple[float, ...]:
    """Right-hand side of state + pose, and the power terms of the energy audit.

    ``y`` = 8 states + pose (x, y, θ) (further entries are ignored), ``u`` the applied
    voltages, ``brake`` the parking brakes' forces while they hold. Returns the 8 of
    :func:`dynamics`, the pose's 3 (x', y', θ' of :mod:`~epw_plant.pose`), then the energy
    audit's 5 powers (W): both motors' input and copper loss, the chassis' friction, the
    power raised against the slope, the power the brakes absorb.
    """
    return stage_rates(t, y, None, 0.0, (u, m, brake))


def stage_rates(t: float, y: Sequence[float], dy: Sequence[float] | None, c: float,
                args: tuple[Sequence[float], PlantModel, BrakeForce | None]
                ) -> tuple[float, ...]:
    """:func:`rates` at the RK4 stage state ``y + c dy`` (``dy`` None: at ``y``) for
    ``args = (u, m, brake)``: the integrator's :data:`~epw_plant.integrator.StageRhs`.

    The parts' formulas fused (see the module's docstring); each block names its part.
    """
    u, m, brake = args
    if dy is None:
        v_r, v_l, i_dr, i_dl, i_qr, i_ql, th = y[1], y[3], y[4], y[5], y[6], y[7], y[10]
    else:
        v_r = y[1] + c * dy[1]
        v_l = y[3] + c * dy[3]
        i_dr = y[4] + c * dy[4]
        i_dl = y[5] + c * dy[5]
        i_qr = y[6] + c * dy[6]
        i_ql = y[7] + c * dy[7]
        th = y[10] + c * dy[10]
    if brake is None:
        f_r = f_l = 0.0
    elif dy is None:
        f_r, f_l = brake(y[0], v_r, y[2], v_l)
    else:
        f_r, f_l = brake(y[0] + c * dy[0], v_r, y[2] + c * dy[2], v_l)
    (R_s, L_d, L_q, phi_f, iL_d, iL_q, k_rel, k_pm, k_w, R, c_v, ia, ib, t_sin, g_rim, k_fr,
     weight, i_track) = m.consts
    v_dr, v_dl, v_qr, v_ql = u
    grade = m.grade(t)
    sin_psi = grade / math.sqrt(1.0 + grade * grade)  # chassis.slope_sine
    # pmsm.torque of each motor, chassis.wheel_accelerations
    cem_r = (k_rel * i_dr + k_pm) * i_qr
    cem_l = (k_rel * i_dl + k_pm) * i_ql
    t_slope = t_sin * sin_psi
    if f_r or f_l:
        q_r = R * (cem_r + t_slope + g_rim * f_r) - c_v * v_r
        q_l = R * (cem_l + t_slope + g_rim * f_l) - c_v * v_l
    else:
        q_r = R * (cem_r + t_slope) - c_v * v_r
        q_l = R * (cem_l + t_slope) - c_v * v_l
    w_r = k_w * v_r  # the gear: electrical speed P Ω
    w_l = k_w * v_l
    v = 0.5 * (v_r + v_l)  # pose.pose_rates
    return (
        v_r,
        ia * q_r - ib * q_l,
        v_l,
        ia * q_l - ib * q_r,
        # pmsm.current_rates of each motor
        (-R_s * i_dr + w_r * L_q * i_qr + v_dr) * iL_d,
        (-R_s * i_dl + w_l * L_q * i_ql + v_dl) * iL_d,
        (-R_s * i_qr - w_r * (L_d * i_dr + phi_f) + v_qr) * iL_q,
        (-R_s * i_ql - w_l * (L_d * i_dl + phi_f) + v_ql) * iL_q,
        v * math.cos(th),
        v * math.sin(th),
        (v_r - v_l) * i_track,
        # power_terms: pmsm.input_power, pmsm.copper_loss, chassis' friction, gravity, brake
        (v_dr * i_dr + v_qr * i_qr) + (v_dl * i_dl + v_ql * i_ql),
        R_s * (i_dr * i_dr + i_qr * i_qr) + R_s * (i_dl * i_dl + i_ql * i_ql),
        k_fr * (v_r * v_r + v_l * v_l),
        weight * sin_psi * (v_r + v_l),
        -(f_r * v_r + f_l * v_l),
    )


def stored_energy(m: PlantModel, x: Sequence[float]) -> tuple[float, float]:
    """Kinetic energy of the chassis and magnetic energy of both motors (J) in state ``x``."""
    mot = m.motor
    return (kinetic_energy(m.chassis, x[1], x[3]),
            magnetic_energy(mot, x[4], x[6]) + magnetic_energy(mot, x[5], x[7]))


def wheel_torques(x: Sequence[float], m: PlantModel, cem: tuple[float, float], grade: float
                  ) -> tuple[float, float]:
    """Torque the gearbox applies on each wheel (N*m), right and left, in state ``x`` under
    the motor torques ``cem`` (N*m) on ``grade`` (tan ψ)."""
    ch = m.chassis
    a_r, a_l = wheel_accelerations(ch, cem[0], cem[1], x[1], x[3], slope_sine(grade))
    return gearbox_torque(ch, cem[0], x[1], a_r), gearbox_torque(ch, cem[1], x[3], a_l)
