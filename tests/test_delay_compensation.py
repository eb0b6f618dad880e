"""The controller's delay compensation: what it predicts, and that it is what a one-sample
computation delay needs on the paper scenario (README, "Sensors, delay and model mismatch")."""

from __future__ import annotations

import dataclasses

import pytest

from epw_controller.smc import (
    ControllerError,
    ControllerParams,
    Measurement,
    SlidingModeController,
    predict_currents,
)
from epw_plant.params import EPWParams
from epw_plant.pmsm import PMSM
from epw_sim.offline import run
from epw_sim.scenario import load_scenario

P = EPWParams()
TS = 1e-3
REF = (((1.0, 1.0), (50.0, 50.0), (5.0, 5.0)), ((1.05, 1.05), (50.0, 50.0), (5.0, 5.0)))


def test_the_law_acts_on_the_currents_predicted_under_the_commands_in_flight():
    meas = Measurement((1.0, 1.0), (50.0, 49.0), (0.01, -0.02), (2.0, 2.1))
    plain = SlidingModeController(P, ControllerParams(), TS)
    comp = SlidingModeController(P, ControllerParams(delay_compensation=1), TS)
    first = comp.update(meas, *REF)
    # nothing in flight yet: the drive applies 0 V over the coming sample
    w_e = P.P / P.gear_ratio * 50.0
    i0 = predict_currents(PMSM.from_params(P), 0.01, 2.0, w_e, [(0.0, 0.0)], TS)
    ref = plain.update(meas._replace(i_d=(i0[0], 0.0), i_q=(i0[1], 0.0)), *REF)
    assert first.v_q[0] == ref.v_q[0] and first.v_d[0] == ref.v_d[0]
    # the next sample: the first command is the one in flight
    second = comp.update(meas, *REF)
    i1 = predict_currents(PMSM.from_params(P), 0.01, 2.0, w_e,
                          [(first.v_d[0], first.v_q[0])], TS)
    ref2 = plain.update(meas._replace(i_d=(i1[0], 0.0), i_q=(i1[1], 0.0)), *REF)
    assert second.v_q[0] == ref2.v_q[0]
    with pytest.raises(ControllerError, match="delay_compensation=-1"):
        ControllerParams(delay_compensation=-1)


@pytest.fixture(scope="module")
def delayed():
    scn = load_scenario()
    return dataclasses.replace(scn, sensors=dataclasses.replace(scn.sensors, delay_samples=1))


def _max_error(scn) -> tuple[float, str]:
    worst = [0.0]
    R = scn.params.R

    def on_step(rec):
        for w in range(2):
            worst[0] = max(worst[0], abs(rec.truth.wheel_angle[w] - rec.ref0[0][w]) * R)

    res = run(scn, on_step)
    return worst[0], res.drive.state.value


def test_one_sample_of_delay_needs_the_compensation(delayed):
    comp = dataclasses.replace(delayed, controller=dataclasses.replace(
        delayed.controller, delay_compensation=1))
    err, state = _max_error(comp)
    assert state == "running" and err < 5e-5  # 0.032 mm (perfect drive: 0.013 mm)
    err, state = _max_error(delayed)
    assert state != "running" and err > 1.0  # diverges in the cruise; the drive stops it
