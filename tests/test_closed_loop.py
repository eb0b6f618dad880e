"""The paper scenario in closed loop (Ts = 1 ms, controller blind to the slope): what must hold."""

from __future__ import annotations

import inspect
import json
from pathlib import Path

import numpy as np
import pytest

from epw_controller.smc import Measurement, SlidingModeController
from epw_sim.offline import run
from epw_sim.scenario import load_scenario

GOLDEN = Path(__file__).parent / "golden" / "paper_fsmc.json"


def test_fsmc_tracks_the_paper_scenario(paper_run):
    r = paper_run("fsmc")
    err = np.abs(r.err)
    assert err[-1].max() <= 1e-4  # both wheels end within 0.1 mm of their final references
    assert err.max(axis=0).max() <= 3e-3
    assert r.v_mag.max() <= 120.0
    assert np.abs(r.i_d).max() <= 0.05
    assert r.pos[-1, 1] > r.pos[-1, 0]  # right turn: the left wheel ends ahead
    assert r.pos[-1, 1] - r.pos[-1, 0] > 1e-3


def test_fsmc_with_halved_inertia_stays_stable(paper_run):
    r = paper_run("fsmc", 0.5)
    assert np.abs(r.err).max() <= 5e-3
    assert np.abs(r.err[-1]).max() <= 1e-4
    assert np.isfinite(r.v_q).all()


def test_smc_tracks_and_fsmc_removes_the_chattering(paper_run):
    smc, fsmc = paper_run("smc"), paper_run("fsmc")
    assert np.abs(smc.err).max() <= 3e-3
    ratio = smc.tv_vq_per_s() / fsmc.tv_vq_per_s()
    assert (ratio >= 20).all(), ratio


def test_slope_moves_torque_but_not_tracking(paper_run):
    # docs/model.md: the paper's "no effect" claim is wrong for torque; the motors hold at the end
    r = paper_run("fsmc")
    i_hold = r.scn.params.holding_current(0.10)
    assert r.i_q[-1] == pytest.approx([i_hold, i_hold], rel=0.02)
    before = r.i_q[(r.t > 4.3) & (r.t < 4.5)].mean()
    after = r.i_q[(r.t > 5.6) & (r.t < 6.0)].mean()
    assert after - before > 0.9 * i_hold


def test_controller_sees_only_measurable_quantities():
    # a structural check: the measurement holds encoders and currents, nothing else
    fields = set(inspect.signature(Measurement).parameters)
    assert fields == {"alpha", "omega", "i_d", "i_q"}
    params = set(inspect.signature(SlidingModeController.update).parameters)
    assert params == {"self", "meas", "ref0", "ref1"}


def _golden_numbers(kind: str = "fsmc", **params) -> dict[str, float]:
    scn = load_scenario().with_overrides(controller=kind)
    if params:
        import dataclasses

        scn = dataclasses.replace(scn, params=scn.params.replace(**params))
    res = run(scn)
    out = res.last.out
    return {
        "final_S_r": out.wheel_angle[0] * scn.params.R,
        "final_S_l": out.wheel_angle[1] * scn.params.R,
        "final_i_q_r": out.i_q[0],
        "final_i_q_l": out.i_q[1],
        "final_x": out.pose[0],
        "final_y": out.pose[1],
        "final_heading": out.pose[2],
        "e_in": res.audit.e_in,
    }


def test_golden_run_is_reproduced():
    got = _golden_numbers()
    want = json.loads(GOLDEN.read_text())
    for key, val in want.items():
        assert got[key] == pytest.approx(val, rel=1e-9, abs=1e-12), key


def test_a_changed_parameter_changes_the_golden_run():
    want = json.loads(GOLDEN.read_text())
    got = _golden_numbers(R_s=2.56 * 1.05)
    assert abs(got["e_in"] - want["e_in"]) > 1.0
    assert got["final_i_q_r"] != pytest.approx(want["final_i_q_r"], rel=1e-9)
