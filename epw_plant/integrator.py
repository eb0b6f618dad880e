"""Fixed-step integration of the plant under zero-order-hold voltages.

Integrator: classical 4th-order Runge-Kutta (:func:`rk4`, over the right-hand side it is
given) with ``substeps`` equal sub-steps per sample period ``ts``. It is explicit, fixed-step
and deterministic (the same inputs give bit-identical states), which lockstep SIL and golden
runs need; the caller gives the count (the scenario's ``plant.substeps``, 2 in the
paper's). Accuracy: with 2 sub-steps at ``ts`` = 1 ms the wheel positions of the paper
scenario stay within 1e-6 m of scipy's DOP853 at rtol 1e-10 on the same held voltages
(``tests/test_plant_physics.py``); the d-q coupling oscillates at P Ω ≈ 1800 rad/s at cruise,
hence the sub-steps.

The energy audit integrals are quadrature states of the same RK4 (Simpson weights on the stage
powers of the model's parts), so the audit closes to the integrator's accuracy.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from epw_core.errors import EpwError
from epw_core.validate import integer, positive
from epw_plant.model import N_POSE, N_STATE, BrakeForce, PlantModel, stage_rates, stored_energy

StageRhs = Callable[[float, Sequence[float], "Sequence[float] | None", float, Any],
                    Sequence[float]]
"""``f(t, y, dy, c, args) -> y'``: the derivatives at time t (s) and the stage state
``y + c dy`` (``dy`` None: at ``y``), ``args`` passed through (one object, so a call builds no
tuple). f forms only the entries of the stage state it reads, so a stage builds no vector;
entries it never reads are quadratures (the energy audit)."""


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


def rk4(f: StageRhs, t0: float, y: list[float], h: float, n: int, args: object = None
        ) -> list[float]:
    """``n`` classical RK4 steps of size ``h`` (s) from ``(t0, y)`` of ``y' = f(t, y, args)``
    (in the stage form of :data:`StageRhs`)."""
    h2 = 0.5 * h
    h6 = h / 6.0
    for j in range(n):
        t = t0 + j * h
        k1 = f(t, y, None, 0.0, args)
        k2 = f(t + h2, y, k1, h2, args)
        k3 = f(t + h2, y, k2, h2, args)
        k4 = f(t + h, y, k3, h, args)
        y = [yi + h6 * (a + 2.0 * (b + c) + d) for yi, a, b, c, d in zip(y, k1, k2, k3, k4)]
    return y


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
        self._k0, self._w0 = stored_energy(model, x0)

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
        e_in, e_cu, e_fr, w_g, e_br = self._energy
        e_kin, e_mag = stored_energy(self.model, self.x)
        return EnergyAudit(e_in, e_cu, e_fr, w_g, e_kin - self._k0, e_mag - self._w0, e_br)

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
        # state + pose + the audit integrals: one vector, so RK4 treats them alike
        y = rk4(stage_rates, self.t, self.y + self._energy, self.ts / self.substeps,
                self.substeps, (applied[0], self.model, brake))
        ny = N_STATE + N_POSE
        self.y = y[:ny]
        self._energy = y[ny:]
        self.k += 1
        return applied
