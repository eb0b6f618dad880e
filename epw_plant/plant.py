"""The plant as a drive sees it: measured outputs at t_k and a step under held voltages.

Used unchanged by the plant node and the offline simulation, so both give the same numbers.
``output`` is what the plant publishes: with the drive's sensors on (``epw_plant.sensors``),
its angles, speeds and currents are the measured ones (what the controller sees); ``truth`` is
the exact state. With ``delay_samples`` d, ``step`` applies the command given d samples
earlier (then the inverter limit); with the sensors off both are what they were.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from epw_plant.integrator import EnergyAudit, PlantStepper
from epw_plant.model import BrakeForce, PlantModel, wheel_torques
from epw_plant.pmsm import torque
from epw_plant.pose import twist
from epw_plant.sensors import CommandDelay, Measured, SensorModel, SensorParams


class PlantOutput(NamedTuple):
    """Everything the plant publishes at one sample; pairs are (right, left)."""

    t: float  # s
    wheel_angle: tuple[float, float]  # α = S / R (rad)
    wheel_speed: tuple[float, float]  # rad/s
    wheel_torque: tuple[float, float]  # C_F on the wheel (N*m)
    rotor_angle: tuple[float, float]  # α / σ (rad)
    rotor_speed: tuple[float, float]  # Ω (rad/s)
    cem: tuple[float, float]  # N*m
    i_d: tuple[float, float]  # A
    i_q: tuple[float, float]  # A
    pose: tuple[float, float, float]  # x (m), y (m), heading (rad)
    speed: float  # v (m/s)
    yaw_rate: float  # rad/s
    grade: float  # tan(ψ)


class AppliedVoltage(NamedTuple):
    """Voltages the inverter applies over the coming period, (right, left)."""

    v_d: tuple[float, float]
    v_q: tuple[float, float]
    magnitude: tuple[float, float]
    saturated: bool


class Plant:
    """Wheelchair plant at sample period ``ts`` (see ``PlantStepper`` for the integrator)."""

    def __init__(
        self,
        model: PlantModel,
        ts: float,
        substeps: int,
        v_bus_limit: float | None = None,
        x0: Sequence[float] | None = None,
        sensors: SensorParams | None = None,
    ) -> None:
        self.model = model
        self.stepper = PlantStepper(model, ts, substeps, v_bus_limit, x0)
        self.saturation_count = 0
        sp = sensors
        # None when off: the hot path tests one attribute
        self.sensors = (SensorModel(sp, model.params.P, model.params.gear_ratio, ts)
                        if sp is not None and sp.measuring else None)
        self.delay = (CommandDelay(sp.delay_samples, (0.0, 0.0, 0.0, 0.0))
                      if sp is not None and sp.delay_samples else None)
        self._measured: Measured | None = None
        self._measure()

    def _measure(self) -> None:
        """The sensors' reading of the current sample (once per sample, in order)."""
        if self.sensors is None:
            return
        x = self.stepper.x
        sr = self.model.chassis.gear_radius
        self._measured = self.sensors.measure((x[0] / sr, x[2] / sr), (x[1] / sr, x[3] / sr),
                                              (x[4], x[5]), (x[6], x[7]))

    @property
    def k(self) -> int:
        """Index of the current sample."""
        return self.stepper.k

    def output(self) -> PlantOutput:
        """What the plant publishes at the current sample: ``truth`` with the drive's
        measured angles, speeds and currents (the same as ``truth`` with the sensors off)."""
        out = self.truth()
        m = self._measured
        if m is None:
            return out
        return out._replace(wheel_angle=m.wheel_angle, wheel_speed=m.wheel_speed,
                            rotor_angle=m.rotor_angle, rotor_speed=m.rotor_speed,
                            i_d=m.i_d, i_q=m.i_q)

    def truth(self) -> PlantOutput:
        """The exact state at the current sample."""
        st = self.stepper
        m = self.model
        x = st.x
        t = st.t
        R = m.params.R
        sr = m.chassis.gear_radius
        px, py, th = st.pose
        speed, yaw_rate = twist(x[1], x[3], m.chassis.inv_track)
        cem = (torque(m.motor, x[4], x[6]), torque(m.motor, x[5], x[7]))
        grade = m.grade(t)
        return PlantOutput(
            t=t,
            wheel_angle=(x[0] / R, x[2] / R),
            wheel_speed=(x[1] / R, x[3] / R),
            wheel_torque=wheel_torques(x, m, cem, grade),
            rotor_angle=(x[0] / sr, x[2] / sr),
            rotor_speed=(x[1] / sr, x[3] / sr),
            cem=cem,
            i_d=(x[4], x[5]),
            i_q=(x[6], x[7]),
            pose=(px, py, math.atan2(math.sin(th), math.cos(th))),
            speed=speed,
            yaw_rate=yaw_rate,
            grade=grade,
        )

    def step(self, v_d: Sequence[float], v_q: Sequence[float],
             brake: BrakeForce | None = None) -> AppliedVoltage:
        """Apply the commanded (right, left) voltages over one period and advance; ``brake``:
        the parking brakes' forces while they hold (``drive.ParkingBrake.force``). With a
        computation delay, the command of ``delay_samples`` earlier is applied instead."""
        cmd: Sequence[float] = (v_d[0], v_d[1], v_q[0], v_q[1])
        if self.delay is not None:
            cmd = self.delay.push(cmd)
        u, mags, sat = self.stepper.step(cmd, brake)
        if sat:
            self.saturation_count += 1
        if self.sensors is not None:
            self._measure()
        return AppliedVoltage((u[0], u[1]), (u[2], u[3]), mags, sat)

    def preview(self, v_d: Sequence[float], v_q: Sequence[float]) -> AppliedVoltage:
        """The voltages ``step`` would apply, without advancing."""
        cmd: Sequence[float] = (v_d[0], v_d[1], v_q[0], v_q[1])
        if self.delay is not None:
            cmd = self.delay.peek(cmd)
        u, mags, sat = self.stepper.apply_limit(cmd)
        return AppliedVoltage((u[0], u[1]), (u[2], u[3]), mags, sat)

    def audit(self) -> EnergyAudit:
        """Energy balance since the start."""
        return self.stepper.audit()
