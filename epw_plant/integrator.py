"""Fixed-step integration of the plant under zero-order-hold voltages.

Integrator: classical 4th-order Runge-Kutta with ``substeps`` equal sub-steps per sample period
``ts``. It is explicit, fixed-step and deterministic (the same inputs give bit-identical
states), which lockstep SIL and golden runs need; the caller gives the count (the scenario's
``plant.substeps``, 2 in the paper's). Accuracy: with 4 sub-steps at ``ts`` = 1 ms the wheel
positions of the paper scenario stay within 1e-6 m of scipy's DOP853 at rtol 1e-10 on the same
held voltages (``tests/test_plant_accuracy.py``); the d-q coupling oscillates at P Ω ≈ 1800
rad/s at cruise, hence the sub-steps.

The energy audit integrals are quadrature states of the same RK4 (Simpson weights on the stage
powers), so the audit closes to the integrator's accuracy.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from epw_msgs_py.errors import EpwError
from epw_msgs_py.validate import integer, positive
from epw_plant.model import (
    N_POSE,
    N_STATE,
    PlantModel,
    kinetic_energy,
    magnetic_energy,
    rates,
    rhs,
)

BrakeForce = Callable[[float, float, float, float], tuple[float, float]]
"""(S_r, S_r', S_l, S_l') -> brake forces (N) on the wheels (see drive.ParkingBrake.force)."""


class IntegratorError(EpwError):
    """A bad time step, sub-step count or voltage limit."""


@dataclass
class EnergyAudit:
    """Energy integrals (J) since the start and the residual of the balance."""

    e_in: float
    e_copper: float
    e_friction: float
    w_gravity: float
    d_kinetic: float
    d_magnetic: float
    e_brake: float = 0.0  # absorbed by the parking brakes (slip, damping, lock spring)

    @property
    def residual(self) -> float:
        """Input minus (losses + stored + work), J."""
        return self.e_in - (
            self.e_copper + self.e_friction + self.w_gravity + self.d_kinetic + self.d_magnetic
            + self.e_brake
        )

    @property
    def relative_residual(self) -> float:
        """Residual over the electrical input energy (dimensionless)."""
        return abs(self.residual) / max(abs(self.e_in), 1e-12)


def limit_voltage(
    v_d: float, v_q: float, v_max: float | None
) -> tuple[float, float, float, bool]:
    """Inverter limit: scale (v_d, v_q) so |V| ≤ v_max. Returns (v_d, v_q, |V|, saturated)."""
    mag = math.hypot(v_d, v_q)
    if v_max is None or mag <= v_max:
        return v_d, v_q, mag, False
    k = v_max / mag
    return v_d * k, v_q * k, v_max, True


class PlantStepper:
    """Advances the plant by one sample period under held voltages.

    ``step(u_cmd)`` applies the inverter limit to the commanded ``[v_d_r, v_d_l, v_q_r, v_q_l]``,
    integrates over ``[t_k, t_k + ts]`` and returns the applied voltages.
    """

    def __init__(
        self,
        model: PlantModel,
        ts: float,
        substeps: int,
        v_bus_limit: float | None = None,
        x0: Sequence[float] | None = None,
    ) -> None:
        positive("time step ts", ts, unit="s", error=IntegratorError)
        integer("substeps", substeps, lo=1, error=IntegratorError)
        if v_bus_limit is not None:
            positive("v_bus_limit", v_bus_limit, unit="V, or None (off)", error=IntegratorError)
        self.model = model
        self.ts = float(ts)
        self.substeps = substeps
        self.v_bus_limit = v_bus_limit
        x0 = [0.0] * N_STATE if x0 is None else [float(v) for v in x0]
        if len(x0) != N_STATE:
            raise IntegratorError(f"x0 has {len(x0)} entries, the model has {N_STATE} states")
        self.y: list[float] = x0 + [0.0] * N_POSE
        self.k = 0
        self._energy = [0.0, 0.0, 0.0, 0.0, 0.0]
        self._k0 = kinetic_energy(model, x0)
        self._w0 = magnetic_energy(model.params, x0)

    @property
    def t(self) -> float:
        """Simulated time of the current state (s)."""
        return self.k * self.ts

    @property
    def x(self) -> list[float]:
        """The 8 model states at ``t``."""
        return self.y[:N_STATE]

    @property
    def pose(self) -> tuple[float, float, float]:
        """Planar pose (x m, y m, heading rad) at ``t``."""
        return self.y[N_STATE], self.y[N_STATE + 1], self.y[N_STATE + 2]

    def audit(self) -> EnergyAudit:
        """The energy balance since the start."""
        x = self.x
        e_in, e_cu, e_fr, w_g, e_br = self._energy
        return EnergyAudit(
            e_in,
            e_cu,
            e_fr,
            w_g,
            kinetic_energy(self.model, x) - self._k0,
            magnetic_energy(self.model.params, x) - self._w0,
            e_br,
        )

    def apply_limit(self, u_cmd: Sequence[float]) -> tuple[list[float], tuple[float, float], bool]:
        """Applied voltages, their magnitudes (right, left) and whether either saturated."""
        vdr, vqr, mag_r, sat_r = limit_voltage(u_cmd[0], u_cmd[2], self.v_bus_limit)
        vdl, vql, mag_l, sat_l = limit_voltage(u_cmd[1], u_cmd[3], self.v_bus_limit)
        return [vdr, vdl, vqr, vql], (mag_r, mag_l), sat_r or sat_l

    def step(self, u_cmd: Sequence[float], brake: BrakeForce | None = None
             ) -> tuple[list[float], tuple[float, float], bool]:
        """Integrate one sample period under ``u_cmd`` (and the parking brakes' ``brake``
        forces, evaluated at every stage); returns ``apply_limit(u_cmd)``."""
        applied = self.apply_limit(u_cmd)
        if brake is not None:
            self._step_braked(applied[0], brake)
            return applied
        u = applied[0]
        m = self.model
        n = self.substeps
        h = self.ts / n
        h2 = 0.5 * h
        h6 = h / 6.0
        t0 = self.t
        # state + pose + the four audit integrals: one vector, so RK4 treats them alike
        y = self.y + self._energy
        for j in range(n):
            t = t0 + j * h
            # stages need only the states the right-hand side reads (speeds, currents, θ)
            _, vr, _, vl, idr, idl, iqr, iql, _, _, th = y[:11]
            k1 = rhs(t, vr, vl, idr, idl, iqr, iql, th, u, m)
            k2 = rhs(t + h2, vr + h2 * k1[1], vl + h2 * k1[3], idr + h2 * k1[4],
                     idl + h2 * k1[5], iqr + h2 * k1[6], iql + h2 * k1[7], th + h2 * k1[10], u, m)
            k3 = rhs(t + h2, vr + h2 * k2[1], vl + h2 * k2[3], idr + h2 * k2[4],
                     idl + h2 * k2[5], iqr + h2 * k2[6], iql + h2 * k2[7], th + h2 * k2[10], u, m)
            k4 = rhs(t + h, vr + h * k3[1], vl + h * k3[3], idr + h * k3[4],
                     idl + h * k3[5], iqr + h * k3[6], iql + h * k3[7], th + h * k3[10], u, m)
            y = [yi + h6 * (a + 2.0 * (b + c) + d) for yi, a, b, c, d in zip(y, k1, k2, k3, k4)]
        ny = N_STATE + N_POSE
        self.y = y[:ny]
        self._energy = y[ny:]
        self.k += 1
        return applied

    def _step_braked(self, u: Sequence[float], brake: BrakeForce) -> None:
        """RK4 as in :meth:`step` on the whole vector, with the brake forces of each stage
        (only while a brake holds: the unbraked path stays lean)."""
        m = self.model
        n = self.substeps
        h = self.ts / n
        t0 = self.t
        y = self.y + self._energy

        def f(t: float, z: list[float]) -> tuple[float, ...]:
            return rates(t, z, u, m, brake(z[0], z[1], z[2], z[3]))

        for j in range(n):
            t = t0 + j * h
            k1 = f(t, y)
            k2 = f(t + 0.5 * h, [a + 0.5 * h * b for a, b in zip(y, k1)])
            k3 = f(t + 0.5 * h, [a + 0.5 * h * b for a, b in zip(y, k2)])
            k4 = f(t + h, [a + h * b for a, b in zip(y, k3)])
            y = [yi + h / 6.0 * (a + 2.0 * (b + c) + d)
                 for yi, a, b, c, d in zip(y, k1, k2, k3, k4)]
        ny = N_STATE + N_POSE
        self.y = y[:ny]
        self._energy = y[ny:]
        self.k += 1
