"""Table 1 of the paper: the wheelchair and PMSM parameters, the one place they are written.

All values SI. The gear ratio σ is called ``gear_ratio`` so it cannot be confused with the
sliding surface. Ratings (``P_n`` ... ``Cem_n``) are for checks and warnings only, never clamps
(Table 1 is not self-consistent; see ``docs/model.md``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import yaml

from epw_core.errors import EpwError
from epw_core.validate import integer, number


class ParameterError(EpwError):
    """A parameter value that violates its rule; the message names field, value and rule."""


def _meta(unit: str, meaning: str, rule: str = "> 0") -> dict[str, str]:
    return {"unit": unit, "meaning": meaning, "rule": rule}


@dataclass(frozen=True)
class EPWParams:
    """Wheelchair + two PMSM parameters (Table 1). Construction validates every field."""

    M: float = field(default=210.0, metadata=_meta("kg", "EPW with operator mass"))
    m_w: float = field(default=2.0, metadata=_meta("kg", "mass of a driving wheel"))
    L: float = field(default=0.57, metadata=_meta("m", "track width (between driving wheels)"))
    l: float = field(default=0.87, metadata=_meta("m", "length of the EPW (wheelbase)"))
    R: float = field(default=0.17, metadata=_meta("m", "driving wheel radius"))
    J: float = field(default=16.08, metadata=_meta("kg*m^2", "yaw moment of inertia of the EPW"))
    J_w: float = field(default=0.0289, metadata=_meta("kg*m^2", "driving wheel inertia"))
    g: float = field(default=9.81, metadata=_meta("m/s^2", "gravity"))
    f_w: float = field(default=0.008, metadata=_meta("N*m*s/rad", "wheel viscous friction", ">= 0"))
    gear_ratio: float = field(default=0.03, metadata=_meta("1", "gear ratio σ (wheel/motor)"))
    J_a: float = field(default=0.0008, metadata=_meta("kg*m^2", "motor rotor inertia"))
    f_v: float = field(default=5e-5, metadata=_meta("N*m*s/rad", "motor viscous friction", ">= 0"))
    R_s: float = field(default=2.56, metadata=_meta("ohm", "stator resistance per phase"))
    L_d: float = field(default=0.0064, metadata=_meta("H", "d-axis stator inductance"))
    L_q: float = field(default=0.0056, metadata=_meta("H", "q-axis stator inductance"))
    phi_f: float = field(default=0.06, metadata=_meta("Wb", "permanent-magnet flux"))
    P: int = field(default=4, metadata=_meta("1", "pole pairs", "integer >= 1"))
    P_n: float = field(default=400.0, metadata=_meta("W", "rated power"))
    N_n: float = field(default=3000.0, metadata=_meta("rpm", "rated speed"))
    V_n: float = field(default=120.0, metadata=_meta("V", "rated voltage"))
    I_n: float = field(default=2.0, metadata=_meta("A", "rated current"))
    Cem_n: float = field(default=1.27, metadata=_meta("N*m", "rated torque"))

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            where, value, rule = f"parameter {f.name}", getattr(self, f.name), f.metadata["rule"]
            if rule == "integer >= 1":
                integer(where, value, lo=1, error=ParameterError)
            else:  # "> 0" or ">= 0"
                unit = "" if f.metadata["unit"] == "1" else f.metadata["unit"]
                number(where, value, lo=0.0, lo_open=rule == "> 0", unit=unit,
                       error=ParameterError)

    # --- derived coefficients of eq. (10); cached because the dataclass is frozen ----------
    @cached_property
    def a(self) -> float:
        """Diagonal of Je, eq. (10) (kg*m^2 referred as in the paper)."""
        s = self.gear_ratio
        return self.J_a / s + s * (
            self.J_w + (self.M / 4 + self.m_w) * self.R**2 + (self.R / self.L) ** 2 * self.J
        )

    @cached_property
    def b(self) -> float:
        """Off-diagonal of Je, eq. (10)."""
        return self.gear_ratio * self.R**2 * (self.M / 4 - self.J / self.L**2)

    @cached_property
    def c(self) -> float:
        """Viscous term of Ce, eq. (10)."""
        return self.f_v / self.gear_ratio + self.gear_ratio * self.f_w

    @cached_property
    def grade_force_mass(self) -> float:
        """Mass per driving wheel that the slope acts on, M/2 + m_w (kg)."""
        return self.M / 2 + self.m_w

    def slope_torque(self, grade: float) -> float:
        """Load torque T of eq. (10) at the motor shaft (N*m) for a grade tan(ψ)."""
        sin_psi = grade / math.sqrt(1.0 + grade * grade)
        return -self.gear_ratio * self.grade_force_mass * self.g * self.R * sin_psi

    def holding_current(self, grade: float) -> float:
        """q-axis current (A) that holds the chair at rest on ``grade`` with I_d = 0."""
        return -self.slope_torque(grade) / (self.P * self.phi_f)

    # --- overrides ---------------------------------------------------------------------
    def replace(self, **overrides: Any) -> EPWParams:
        """A copy with ``overrides`` applied (validated; unknown names are an error)."""
        names = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(overrides) - names)
        if unknown:
            raise ParameterError(
                f"unknown parameter(s) {', '.join(unknown)}; known: {', '.join(sorted(names))}"
            )
        return dataclasses.replace(self, **overrides)

    @classmethod
    def from_yaml(cls, path: str | Path) -> EPWParams:
        """Table 1 with the overrides of a YAML mapping ``{name: value}``."""
        path = Path(path)
        try:
            data = yaml.safe_load(path.read_text()) or {}
        except OSError as exc:
            raise ParameterError(f"parameter file {path}: cannot read ({exc.strerror})") from exc
        except yaml.YAMLError as exc:
            raise ParameterError(f"parameter file {path}: not valid YAML ({exc})") from exc
        if not isinstance(data, dict):
            raise ParameterError(f"parameter file {path}: must hold a mapping name: value")
        return cls().replace(**data)

    @classmethod
    def describe(cls) -> list[tuple[str, str, str, str]]:
        """(name, unit, meaning, rule) for every field, for descriptors and docs."""
        return [
            (f.name, f.metadata["unit"], f.metadata["meaning"], f.metadata["rule"])
            for f in dataclasses.fields(cls)
        ]
