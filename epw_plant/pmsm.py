"""One PMSM in the rotor's d-q frame: the electrical ODE, its torque and its power terms.

Power-invariant d-q transform (so the input power is ``v_d i_d + v_q i_q``), eq. (3) and (2)
without the 3/2 factor::

    L_d i_d' = -R_s i_d + ω_e L_q i_q + v_d
    L_q i_q' = -R_s i_q - ω_e (L_d i_d + φ_f) + v_q
    Cem      = P ((L_d - L_q) i_d + φ_f) i_q

with ω_e = P Ω the electrical speed (rad/s) and Ω the rotor speed (rad/s). The motor knows
nothing of the gear or the chassis: the caller gives ω_e (from the chassis' wheel speed) and
takes Cem (to the chassis). Per motor and at every instant the power balance is exact::

    input_power = copper_loss + magnetic_power + air_gap_power

Every function is plain arithmetic, so it takes floats or numpy arrays of samples alike.
"""

from __future__ import annotations

from dataclasses import dataclass

from epw_core.arrays import F
from epw_plant.params import EPWParams


@dataclass(frozen=True, slots=True)
class PMSM:
    """The constants of one motor's ODE (Table 1, SI), precomputed once by :meth:`from_params`."""

    R_s: float  # stator resistance per phase (ohm)
    L_d: float  # d-axis inductance (H)
    L_q: float  # q-axis inductance (H)
    phi_f: float  # permanent-magnet flux (Wb)
    P: int  # pole pairs
    inv_L_d: float  # 1/L_d (1/H)
    inv_L_q: float  # 1/L_q (1/H)
    k_rel: float  # reluctance torque per i_d i_q, P (L_d - L_q) (N*m/A^2)
    k_pm: float  # magnet torque per i_q, P φ_f (N*m/A)

    @classmethod
    def from_params(cls, p: EPWParams) -> PMSM:
        """The motor of Table 1 (both drives use the same one)."""
        return cls(p.R_s, p.L_d, p.L_q, p.phi_f, p.P, 1.0 / p.L_d, 1.0 / p.L_q,
                   p.P * (p.L_d - p.L_q), p.P * p.phi_f)


def current_rates(m: PMSM, i_d: F, i_q: F, w_e: F, v_d: F, v_q: F) -> tuple[F, F]:
    """``(i_d', i_q')`` (A/s) at currents ``i_d``, ``i_q`` (A), electrical speed ``w_e`` = P Ω
    (rad/s) and applied voltages ``v_d``, ``v_q`` (V)."""
    return ((-m.R_s * i_d + w_e * m.L_q * i_q + v_d) * m.inv_L_d,
            (-m.R_s * i_q - w_e * (m.L_d * i_d + m.phi_f) + v_q) * m.inv_L_q)


def torque(m: PMSM, i_d: F, i_q: F) -> F:
    """Electromagnetic torque Cem (N*m) on the rotor."""
    return (m.k_rel * i_d + m.k_pm) * i_q


def input_power(v_d: F, v_q: F, i_d: F, i_q: F) -> F:
    """Electrical power into the motor (W), ``v_d i_d + v_q i_q``."""
    return v_d * i_d + v_q * i_q


def copper_loss(m: PMSM, i_d: F, i_q: F) -> F:
    """Power dissipated in the stator resistance (W), ``R_s (i_d² + i_q²)``."""
    return m.R_s * (i_d * i_d + i_q * i_q)


def magnetic_energy(m: PMSM, i_d: F, i_q: F) -> F:
    """Energy stored in the d-q inductances (J), ``½ (L_d i_d² + L_q i_q²)``."""
    return 0.5 * (m.L_d * i_d * i_d + m.L_q * i_q * i_q)


def magnetic_power(m: PMSM, i_d: F, i_q: F, di_d: F, di_q: F) -> F:
    """Rate of change of :func:`magnetic_energy` (W) given the current rates ``di_d``,
    ``di_q`` (A/s)."""
    return m.L_d * i_d * di_d + m.L_q * i_q * di_q


def air_gap_power(m: PMSM, i_d: F, i_q: F, w_e: F) -> F:
    """Power converted to mechanical (W), Cem Ω = Cem ω_e / P, at electrical speed ``w_e``
    (rad/s)."""
    return torque(m, i_d, i_q) * w_e / m.P
