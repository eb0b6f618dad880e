"""The drive's safety layer without middleware: watchdog, safe stop, brake, self-check, tags."""

from __future__ import annotations

import dataclasses
import math

import pytest

from epw_core.signals import PiecewiseLinear
from epw_msgs_py.auth import CommandAuth, new_key
from epw_msgs_py.errors import ContractError
from epw_plant.drive import (
    BrakeParams,
    DriveParams,
    DriveState,
    DriveSupervisor,
    ParkingBrake,
    check_command,
    check_state,
)
from epw_plant.model import PlantModel
from epw_plant.params import EPWParams, ParameterError
from epw_plant.plant import Plant
from epw_sim.offline import run
from epw_sim.scenario import load_scenario

TS = 1e-3
R = EPWParams().R
AT_REST = ((0.0, 0.0), (0.0, 0.0))


def supervisor(**kw) -> DriveSupervisor:
    return DriveSupervisor(DriveParams(**kw), TS, R)


def feed(sup: DriveSupervisor, k: int, v=(1.0, 2.0)) -> None:
    sup.command(k, 0, *v)
    sup.command(k, 1, *v)


def test_command_check_clamps_within_and_faults_beyond():
    p = DriveParams()
    assert check_command(100.0, 100.0, p, "right") == (False, None)
    assert check_command(0.0, 200.0, p, "right") == (True, None)  # inverter clamps it
    for bad in (math.nan, math.inf, -math.inf):
        chk = check_command(bad, 0.0, p, "left")
        assert chk.fault and "left command" in chk.fault and "finite" in chk.fault
    chk = check_command(0.0, 1e9, p, "right")
    assert chk.fault and "1e+09" in chk.fault and "300" in chk.fault


def test_watchdog_holds_then_trips_exactly_at_the_timeout():
    sup = supervisor(command_timeout=0.05)
    for k in range(100):
        feed(sup, k, (float(k), 10.0))
        act = sup.actuate(k, (0.0, 0.0), (0.0, 0.0))
        assert act.v_d == (float(k), float(k)) and act.state is DriveState.RUNNING
    for k in range(100, 149):  # held, missed
        act = sup.actuate(k, (0.0, 0.0), (0.0, 0.0))
        assert act.v_d == (99.0, 99.0) and act.state is DriveState.RUNNING
    act = sup.actuate(149, (0.0, 0.0), (0.0, 0.0))  # 50 ms since the last command (k = 99)
    assert sup.fault_k == 149 and act.state is DriveState.SAFE_STOP
    assert act.v_d == (0.0, 0.0) and act.v_q == (0.0, 0.0)  # active short circuit
    assert "command timeout" in sup.fault_reason
    assert sup.n.missed == 50 and sup.n.applied == 100


def test_the_watchdog_is_armed_by_the_first_command():
    sup = supervisor(command_timeout=0.05)
    for k in range(500):  # no controller yet: zero volts, no fault
        act = sup.actuate(k, (0.0, 0.0), (0.0, 0.0))
        assert act.state is DriveState.RUNNING and act.v_q == (0.0, 0.0)
    feed(sup, 500)
    sup.actuate(500, (0.0, 0.0), (0.0, 0.0))
    for k in range(501, 551):
        sup.actuate(k, (0.0, 0.0), (0.0, 0.0))
    assert sup.fault_k == 550


def test_one_missing_side_is_a_missed_sample_not_a_half_command():
    sup = supervisor()
    feed(sup, 0, (1.0, 1.0))
    sup.actuate(0, (0.0, 0.0), (0.0, 0.0))
    sup.command(1, 0, 5.0, 5.0)  # right only
    act = sup.actuate(1, (0.0, 0.0), (0.0, 0.0))
    assert act.v_d == (1.0, 1.0) and sup.n.missed == 1
    assert not sup.command(2, 0, 1.0, 1.0) and sup.command(2, 1, 1.0, 1.0)
    assert not sup.command(2, 1, 9.0, 9.0) and sup.n.duplicate == 1


def test_a_fault_command_stops_at_once_and_the_brake_never_releases_by_itself():
    sup = supervisor()
    feed(sup, 0)
    sup.actuate(0, (0.0, 0.0), (0.0, 0.0))
    sup.command(1, 0, math.nan, 0.0)
    assert sup.state is DriveState.SAFE_STOP and sup.n.invalid == 1
    assert sup.release(1) == (False, "the chair is still stopping; the brake is not holding yet")
    brake = BrakeParams()
    k = 1
    while not sup.brake.holding:  # at rest: commanded at once, grips after the delay
        sup.actuate(k, (0.0, 0.0), (0.0, 0.0))
        k += 1
    assert (k - 1 - 1) * TS == pytest.approx(brake.delay, abs=1.5 * TS)
    for j in range(k, k + 20000):  # 20 s of fresh commands: still held
        feed(sup, j)
        act = sup.actuate(j, (0.0, 0.0), (0.0, 0.0))
        assert act.braking and act.v_q == (0.0, 0.0) and act.state is DriveState.HELD
    ok, text = sup.release(k + 20000, commander_alive=False)
    assert not ok and "controller" in text
    ok, _ = sup.release(k + 20000, commander_alive=True)
    assert ok and sup.state is DriveState.RUNNING and not sup.brake.holding
    level, _, values = sup.report()
    assert level == 1 and values["invalid_commands"] == 1


def test_brake_is_commanded_after_engage_after_even_while_creeping():
    sup = supervisor()
    sup.fault(0, "test")
    for k in range(2100):
        sup.actuate(k, (0.0, 0.0), (-0.5, -0.5))  # 0.5 m/s: faster than engage_speed
    assert sup.brake.holding
    assert sup.brake.commanded_at == pytest.approx(BrakeParams().engage_after)


def test_check_state_names_the_variable():
    p = DriveParams()
    x = [0.0] * 8
    assert check_state(x, p) is None
    x[6] = math.nan
    assert str(check_state(x, p)) == "plant state i_q_r=nan: must be finite"
    x[6] = 0.0
    x[3] = 25.0
    assert check_state(x, p).variable == "dS_l"
    x[3] = 0.0
    x[5] = -300.0
    assert "i_d_l" in str(check_state(x, p))


def test_parameters_are_validated_with_the_field():
    with pytest.raises(ParameterError, match="brake.torque"):
        BrakeParams(torque=-1.0)
    with pytest.raises(ParameterError, match="v_fault"):
        DriveParams(v_limit=150.0, v_fault=100.0)
    with pytest.raises(ParameterError, match="command_timeout"):
        DriveParams(command_timeout=math.nan)


# --- the physics of the safe stop ------------------------------------------------------------
def test_controller_lost_at_7s_on_the_grade_stops_within_3s_and_holds():
    """The issue's case offline (same supervisor as the plant node): 2.3 m/s on 10 %."""
    scn = load_scenario(None)
    scn = dataclasses.replace(scn, duration=11.5)
    s_max = [-math.inf]
    trace: list[tuple[float, float, float]] = []

    def on_step(rec) -> None:
        s = 0.5 * (rec.out.wheel_angle[0] + rec.out.wheel_angle[1]) * scn.params.R
        s_max[0] = max(s_max[0], s)
        trace.append((rec.out.t, s, rec.out.speed))

    res = run(scn, on_step, controller_lost_at=7.0)
    sup = res.drive
    assert sup.state is DriveState.HELD
    t_fault = sup.fault_k * scn.ts
    assert 7.0 < t_fault <= 7.0 + DriveParams().command_timeout + 1e-9
    t_held = sup.stopped_k * scn.ts
    assert t_held - 7.0 < 3.0
    s_end = trace[-1][1]
    assert s_max[0] - s_end < 0.05  # rollback
    assert all(abs(v) < 1e-3 for t, _, v in trace if t > t_held + 0.2)  # stays held
    assert abs(trace[-1][1] - [s for t, s, _ in trace if t >= t_held + 0.2][0]) < 1e-3
    au = res.audit
    assert au.e_brake > 0 and au.relative_residual < 1e-5


def _at_rest_on(grade: float, seconds: float) -> float:
    """Centre displacement (m) of a chair at rest on ``grade`` with both brakes holding."""
    model = PlantModel(EPWParams(), 1.0, PiecewiseLinear.from_points([[0.0, grade]]))
    plant = Plant(model, TS, 2)
    brake = ParkingBrake(BrakeParams(delay=0.0), R)
    brake.command(0.0)
    brake.update(0.0, (0.0, 0.0))
    for _ in range(round(seconds / TS)):
        x = plant.stepper.x
        brake.update(plant.stepper.t, (x[0], x[2]))
        plant.step((0.0, 0.0), (0.0, 0.0), brake.force)  # active short circuit too
    x = plant.stepper.x
    return 0.5 * (x[0] + x[2])


def test_brake_holds_the_rated_grade_and_slips_beyond():
    # rated: 42.3 N*m per wheel holds up to about 24 %
    assert abs(_at_rest_on(0.10, 5.0)) < 1e-4
    assert abs(_at_rest_on(0.20, 5.0)) < 1e-4
    assert _at_rest_on(0.40, 2.0) < -0.05  # beyond its rating it slips downhill


def test_unbraked_steps_are_bit_identical_to_the_plain_stepper():
    scn = load_scenario(None)
    a = run(dataclasses.replace(scn, duration=1.0))
    b = run(dataclasses.replace(scn, duration=1.0), drive=DriveParams(command_timeout=1.0))
    assert a.last.out == b.last.out and a.drive.state is DriveState.RUNNING


# --- command tags ----------------------------------------------------------------------------
def test_command_tags_verify_only_for_the_same_key_side_stamp_and_values():
    a = CommandAuth(new_key())
    t = a.tag(0, 5_000_000, 1.25, -3.5)
    assert t == float(int(t)) and 0 <= t < 2**48
    assert a.verify(0, 5_000_000, 1.25, -3.5, t)
    assert not a.verify(1, 5_000_000, 1.25, -3.5, t)
    assert not a.verify(0, 6_000_000, 1.25, -3.5, t)
    assert not a.verify(0, 5_000_000, 1.25, -3.4, t)
    assert not CommandAuth(new_key()).verify(0, 5_000_000, 1.25, -3.5, t)
    assert CommandAuth.from_env({}) is None
    with pytest.raises(ContractError, match="EPW_COMMAND_KEY"):
        CommandAuth("not hex")


def test_controller_inputs_beyond_the_drive_bounds_are_refused():
    from epw_controller.inputs import CURRENT, DRIVE_STATE, REFERENCE, WHEEL_STATES, implausible

    p = DriveParams()
    t = 2_000_000_000  # 2 s: a wheel can be at most 20 m/s * 2 s + 1 m = 41 m away
    ok_ws = (t, (10.0 / R, 10.0 / R), (2.3 / R, 2.3 / R))
    assert implausible(WHEEL_STATES, ok_ws, p, R) is None
    assert "wheel angle" in implausible(WHEEL_STATES, (t, (42.0 / R, 0.0), (0.0, 0.0)), p, R)
    assert "wheel speed" in implausible(WHEEL_STATES, (t, (0.0, 0.0), (0.0, 1e9)), p, R)
    assert implausible(CURRENT, (t, 1.0, 2.0, 0.0), p, R) is None
    assert "current 1e+300 A" in implausible(CURRENT, (t, 0.0, 1e300, 0.0), p, R)
    # the drive state (the controller's one input from the plant): wheels and currents
    ok_st = (*ok_ws, (0.0, 0.1), (2.0, -2.0))
    assert implausible(DRIVE_STATE, ok_st, p, R) is None
    assert "wheel angle" in implausible(DRIVE_STATE, (t, (0.0, -42.0 / R), *ok_st[2:]), p, R)
    assert "wheel speed" in implausible(DRIVE_STATE, (*ok_st[:2], (1e9, 0.0), *ok_st[3:]),
                                        p, R)
    for i_d, i_q in (((1e300, 0.0), (0.0, 0.0)), ((0.0, 0.0), (0.0, -1e300))):
        why = implausible(DRIVE_STATE, (*ok_st[:3], i_d, i_q), p, R)
        assert "current" in why and "1e+300 A" in why, why
    i_max = p.current_max
    assert implausible(DRIVE_STATE, (*ok_st[:3], (0.0, 0.0), (i_max, -i_max)), p, R) is None
    point = ((1.0, 1.0), (10.0, 10.0), (5.0, 5.0))
    assert implausible(REFERENCE, (t, 1_000_000, point, point), p, R) is None
    fast = ((1.0, 1.0), (200.0, 10.0), (5.0, 5.0))
    assert "reference speed" in implausible(REFERENCE, (t, 1_000_000, point, fast), p, R)
    jerky = ((1.0, 1.0), (10.0, 10.0), (5.0, 1e6))
    assert "reference acceleration" in implausible(REFERENCE, (t, 1_000_000, jerky, point), p, R)
