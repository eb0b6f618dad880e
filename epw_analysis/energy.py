"""The energy balance of a recorded run, summed over its sample intervals.

Electrical input, copper loss, mechanical output, friction loss and work against gravity are
integrated interval by interval (:data:`ENERGY_METHOD`); the magnetic energy change is taken
from the first and last samples, and the residuals close the electrical and mechanical
balances.  The physical terms are the model's own (:mod:`epw_plant.pmsm`,
:mod:`epw_plant.chassis`: the functions the plant's energy audit integrates), evaluated on the
recorded samples.  Energies J, from columns in SI units (see :mod:`.topics`).
"""

from __future__ import annotations

import numpy as np

from epw_analysis.topics import (
    CEM_L,
    CEM_R,
    GRADE_C,
    ID_L,
    ID_R,
    IQ_L,
    IQ_R,
    OM_L,
    OM_R,
    VD_L,
    VD_R,
    VEL_L,
    VEL_R,
    VQ_L,
    VQ_R,
)
from epw_msgs_py import contract as c
from epw_plant.chassis import Chassis, friction_power, gravity_power, slope_sine
from epw_plant.params import EPWParams
from epw_plant.pmsm import PMSM, copper_loss, input_power, magnetic_energy

ENERGY_METHOD = (
    "sum over sample intervals [t_k, t_k+1] of the applied (zero-order-hold) voltage of t_k "
    "times the trapezoidal mean of the measured currents at t_k and t_k+1; copper loss, "
    "mechanical output, friction and gravity power by the trapezoid rule on the samples"
)

ENERGY_ROWS = (
    ("electrical input Σ(Vd·Id + Vq·Iq)", "input_J"),
    ("  of which right motor", "input_right_J"),
    ("  of which left motor", "input_left_J"),
    ("copper loss R_s(Id² + Iq²)", "copper_J"),
    ("magnetic energy change", "magnetic_change_J"),
    ("mechanical output Cem·Ω", "mechanical_J"),
    ("electrical residual (input − copper − magnetic − mechanical)", "electrical_residual_J"),
    ("friction loss (Table 1 f_v, f_w)", "friction_J"),
    ("work against gravity", "gravity_work_J"),
    ("kinetic energy change (mechanical − friction − gravity)", "kinetic_change_J"),
)
"""(report label, key) of every quantity of :meth:`EnergyBalance.result`, in report order."""

NEEDED_TOPICS = frozenset((c.RIGHT_MOTOR_VOLTAGE, c.LEFT_MOTOR_VOLTAGE, c.RIGHT_MOTOR_CURRENT,
                           c.LEFT_MOTOR_CURRENT))
"""Without both motors' voltages and currents there is no balance at all."""


class EnergyBalance:
    """Energy integrals of a stream of joined samples, fed block by block.

    ``params`` gives Table 1 (R_s, L_d, L_q, friction, masses, gear); ``wheel_radius`` (m)
    turns the wheel angles and rates of the samples into positions and speeds.
    """

    def __init__(self, params: EPWParams, wheel_radius: float) -> None:
        self.motor = PMSM.from_params(params)
        self.chassis = Chassis.from_params(params)
        self.R = wheel_radius
        self.sums = dict.fromkeys(
            ("input_J", "input_right_J", "input_left_J", "copper_J", "mechanical_J",
             "friction_J", "gravity_work_J"), 0.0)

    def feed(self, a2: np.ndarray, dt: np.ndarray) -> None:
        """Add the intervals between consecutive rows of ``a2`` (samples x columns), ``dt``
        their lengths (s)."""
        k0, k1 = a2[:-1], a2[1:]
        e = self.sums
        mo, ch = self.motor, self.chassis
        for side, (vd, vq, i_d, i_q) in (("right", (VD_R, VQ_R, ID_R, IQ_R)),
                                         ("left", (VD_L, VQ_L, ID_L, IQ_L))):
            # zero-order-hold voltage of t_k times the interval's mean current
            pin = input_power(k0[:, vd], k0[:, vq], 0.5 * (k0[:, i_d] + k1[:, i_d]),
                              0.5 * (k0[:, i_q] + k1[:, i_q]))
            ein = float(np.dot(dt, pin))
            e[f"input_{side}_J"] += ein
            e["input_J"] += ein

        def trap(x: np.ndarray) -> float:
            return float(np.dot(dt, 0.5 * (x[:-1] + x[1:])))

        cu = (copper_loss(mo, a2[:, ID_R], a2[:, IQ_R])
              + copper_loss(mo, a2[:, ID_L], a2[:, IQ_L]))
        e["copper_J"] += trap(cu)
        e["mechanical_J"] += trap(a2[:, CEM_R] * a2[:, OM_R] + a2[:, CEM_L] * a2[:, OM_L])
        v_r = a2[:, VEL_R] * self.R
        v_l = a2[:, VEL_L] * self.R
        e["friction_J"] += trap(friction_power(ch, v_r, v_l))
        e["gravity_work_J"] += trap(gravity_power(ch, slope_sine(a2[:, GRADE_C]), v_r, v_l))

    def result(self, first: np.ndarray, last: np.ndarray,
               has: set[str]) -> dict[str, float | None] | None:
        """The balance (keys of :data:`ENERGY_ROWS`) between the ``first`` and ``last``
        samples; a term whose topics are not all in ``has`` is None, and None without
        :data:`NEEDED_TOPICS`."""
        if not NEEDED_TOPICS <= has:
            return None
        mo = self.motor
        s: dict[str, float] = dict(self.sums)
        e: dict[str, float | None] = dict(s)

        def w_mag(r: np.ndarray) -> float:
            return float(magnetic_energy(mo, r[ID_R], r[IQ_R]) + magnetic_energy(mo, r[ID_L],
                                                                                 r[IQ_L]))

        mag = e["magnetic_change_J"] = w_mag(last) - w_mag(first)
        if c.MOTOR_STATES in has:
            e["electrical_residual_J"] = s["input_J"] - s["copper_J"] - s["mechanical_J"] - mag
            if c.WHEEL_STATES in has:
                e["kinetic_change_J"] = (s["mechanical_J"] - s["friction_J"]
                                         - (s["gravity_work_J"] if c.GRADE in has else 0.0))
        else:
            e["mechanical_J"] = None
        if c.WHEEL_STATES not in has:
            e["friction_J"] = None
            e["gravity_work_J"] = None
        elif c.GRADE not in has:
            e["gravity_work_J"] = None
        return e
