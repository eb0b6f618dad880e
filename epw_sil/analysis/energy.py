"""The energy balance of a recorded run, summed over its sample intervals.

Electrical input, copper loss, mechanical output, friction loss and work against gravity are
integrated interval by interval (:data:`ENERGY_METHOD`); the magnetic energy change is taken
from the first and last samples, and the residuals close the electrical and mechanical
balances.  Every physical term the analysis computes is in :meth:`EnergyBalance.feed` and
:meth:`EnergyBalance.result`.  Energies J, from columns in SI units (see :mod:`.topics`).
"""

from __future__ import annotations

import numpy as np

from epw_msgs_py import contract as c
from epw_plant.params import EPWParams
from epw_sil.analysis.topics import (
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
        self.params = params
        self.R = wheel_radius
        self.sums = dict.fromkeys(
            ("input_J", "input_right_J", "input_left_J", "copper_J", "mechanical_J",
             "friction_J", "gravity_work_J"), 0.0)

    def feed(self, a2: np.ndarray, dt: np.ndarray) -> None:
        """Add the intervals between consecutive rows of ``a2`` (samples x columns), ``dt``
        their lengths (s)."""
        p = self.params
        k0, k1 = a2[:-1], a2[1:]
        e = self.sums
        for side, (vd, vq, i_d, i_q) in (("right", (VD_R, VQ_R, ID_R, IQ_R)),
                                         ("left", (VD_L, VQ_L, ID_L, IQ_L))):
            pin = k0[:, vd] * 0.5 * (k0[:, i_d] + k1[:, i_d]) \
                + k0[:, vq] * 0.5 * (k0[:, i_q] + k1[:, i_q])
            ein = float(np.dot(dt, pin))
            e[f"input_{side}_J"] += ein
            e["input_J"] += ein

        def trap(x: np.ndarray) -> float:
            return float(np.dot(dt, 0.5 * (x[:-1] + x[1:])))

        cu = p.R_s * (a2[:, ID_R] ** 2 + a2[:, IQ_R] ** 2 + a2[:, ID_L] ** 2
                      + a2[:, IQ_L] ** 2)
        e["copper_J"] += trap(cu)
        e["mechanical_J"] += trap(a2[:, CEM_R] * a2[:, OM_R] + a2[:, CEM_L] * a2[:, OM_L])
        vv = a2[:, [VEL_R, VEL_L]] * self.R
        k_fr = p.c / (p.gear_ratio * p.R * p.R)
        e["friction_J"] += trap(k_fr * (vv[:, 0] ** 2 + vv[:, 1] ** 2))
        gg = a2[:, GRADE_C]
        sin_psi = gg / np.sqrt(1.0 + gg * gg)
        e["gravity_work_J"] += trap(p.grade_force_mass * p.g * sin_psi
                                    * (vv[:, 0] + vv[:, 1]))

    def result(self, first: np.ndarray, last: np.ndarray,
               has: set[str]) -> dict[str, float | None] | None:
        """The balance (keys of :data:`ENERGY_ROWS`) between the ``first`` and ``last``
        samples; a term whose topics are not all in ``has`` is None, and None without
        :data:`NEEDED_TOPICS`."""
        if not NEEDED_TOPICS <= has:
            return None
        p = self.params
        e: dict[str, float | None] = dict(self.sums)

        def w_mag(r: np.ndarray) -> float:
            return 0.5 * (p.L_d * (r[ID_R] ** 2 + r[ID_L] ** 2) + p.L_q * (r[IQ_R] ** 2
                                                                            + r[IQ_L] ** 2))

        e["magnetic_change_J"] = w_mag(last) - w_mag(first)
        if c.MOTOR_STATES in has:
            e["electrical_residual_J"] = (e["input_J"] - e["copper_J"] - e["mechanical_J"]
                                          - e["magnetic_change_J"])  # type: ignore[operator]
            if c.WHEEL_STATES in has:
                e["kinetic_change_J"] = (e["mechanical_J"] - e["friction_J"]  # type: ignore
                                         - (e["gravity_work_J"] if c.GRADE in has else 0.0))
        else:
            e["mechanical_J"] = None
        if c.WHEEL_STATES not in has:
            e["friction_J"] = None
            e["gravity_work_J"] = None
        elif c.GRADE not in has:
            e["gravity_work_J"] = None
        return e
