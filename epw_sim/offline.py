"""In-process run of a scenario with the same core code as the nodes (no middleware).

Per sample k: the plant's output at t_k (as its sensors measure it), the steering command of
t_k, the references at t_k and t_k + ts, the controller's command, the drive supervisor's
actuation (the command while it runs; the safe state after a fault), the applied (delayed,
limited) voltage; then the plant advances.
The last sample (t = duration) is measured and controlled but not integrated further.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

from epw_controller.smc import Command, Measurement
from epw_plant.drive import DriveParams, DriveSupervisor
from epw_plant.integrator import EnergyAudit
from epw_plant.plant import AppliedVoltage, PlantOutput
from epw_sim.scenario import Scenario
from epw_trajectory.differential import Ref, reference_angles


class StepRecord(NamedTuple):
    """Everything that happened at sample k (the content of the bag at t_k)."""

    k: int
    t_ns: int
    out: PlantOutput
    delta_cmd: float  # steering command (rad)
    delta: float  # shaped steering angle applied by the differential (rad)
    delta_rate: float  # its rate (rad/s)
    ref0: Ref  # reference at t_k in wheel angles (rad, rad/s, rad/s²)
    ref1: Ref  # reference at t_k + ts
    cmd: Command
    applied: AppliedVoltage
    truth: PlantOutput  # the exact state (``out`` is what the plant published: the sensors')


def measurement(out: PlantOutput) -> Measurement:
    """What the controller sees of a plant output."""
    return Measurement(out.wheel_angle, out.wheel_speed, out.i_d, out.i_q)


@dataclass
class RunResult:
    """End state of a run."""

    scenario: Scenario
    last: StepRecord
    audit: EnergyAudit
    saturation_count: int
    drive: DriveSupervisor  # its state, fault, counters at the end


def run(scn: Scenario, on_step: Callable[[StepRecord], None] | None = None,
        controller_lost_at: float | None = None, drive: DriveParams | None = None) -> RunResult:
    """Simulate ``scn``; ``on_step`` receives every sample's record.  The commands pass the
    drive's supervisor as in the plant node (``drive``: its parameters, default
    ``DriveParams`` with the scenario's inverter limit); from ``controller_lost_at`` (s) on,
    no command reaches it (the controller is gone: the drive's watchdog acts)."""
    plant, sup = scn.plant_config.build(drive)
    gen = scn.trajectory_config.build()
    ctl = scn.controller_config.build()
    k_lost = scn.n_steps + 1 if controller_lost_at is None else round(controller_lost_at / scn.ts)
    R = scn.model.R  # the reference generator's (nominal) wheel radius
    ts_ns = scn.ts_ns
    n = scn.n_steps
    rec = None
    for k in range(n + 1):
        out = plant.output()
        truth = out if plant.sensors is None else plant.truth()
        delta_cmd = scn.steering(out.t)
        delta, delta_rate = gen.delta, gen.delta_rate
        r0, r1 = gen.step(delta_cmd)
        ref0 = reference_angles(r0, R)
        ref1 = reference_angles(r1, R)
        cmd = ctl.update(measurement(out), ref0, ref1)
        if k < k_lost:
            sup.command_pair(k, cmd.v_d, cmd.v_q)  # one command message, as in the SIL
        x = plant.stepper.x
        act = sup.actuate(k, (x[0], x[2]), (x[1], x[3]))
        if k < n:
            applied = plant.step(act.v_d, act.v_q, sup.brake.force if act.braking else None)
        else:
            applied = plant.preview(act.v_d, act.v_q)
        rec = StepRecord(
            k, k * ts_ns, out, delta_cmd, delta, delta_rate, ref0, ref1, cmd, applied, truth
        )
        if on_step is not None:
            on_step(rec)
    assert rec is not None
    return RunResult(scn, rec, plant.audit(), plant.saturation_count, sup)
