"""The ifsmc kind: integral action on the sliding surface with anti-windup (behaviour), the
batched core against the scalar one on it, and the discrete-time analysis against the
simulation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_batch import _batched, assert_same, short

from epw_controller.discrete import Cruise, SampledLoop, cruise_voltage
from epw_controller.integral import integral_step
from epw_controller.smc import ControllerError, ControllerParams
from epw_plant.params import EPWParams
from epw_sim import offline
from epw_sim.batch import run_batch, run_one, vector
from epw_sim.scenario import load_scenario


def paper(**over: object):
    return dataclasses.replace(load_scenario(), **over)


def with_kind(scn, kind: str, **ctl: object):
    return dataclasses.replace(scn, controller=dataclasses.replace(scn.controller, kind=kind,
                                                                   **ctl))


def test_integral_rejects_a_flux_error_fsmc_cannot():
    # 10 % less magnet flux in the plant: the law's back-EMF feed-forward is ~11 V too high
    # at cruise, beyond the fuzzy term's 5 V; the integral supplies it
    base = load_scenario()
    scn = dataclasses.replace(base, params=base.params.replace(phi_f=0.9 * base.params.phi_f))
    fsmc, ifsmc = run_one(with_kind(scn, "fsmc")), run_one(with_kind(scn, "ifsmc"))
    assert fsmc.max_abs_e_m > 1.0  # metres behind
    assert ifsmc.stable and ifsmc.max_abs_e_m < 1e-4
    assert ifsmc.peak_abs_v < 130.0


def test_nominal_plant_keeps_the_fsmc_smoothness():
    fsmc, smc, ifsmc = (run_one(with_kind(load_scenario(), k)) for k in ("fsmc", "smc", "ifsmc"))
    assert ifsmc.max_abs_e_m <= 0.02e-3 and ifsmc.max_abs_e_m < fsmc.max_abs_e_m
    assert ifsmc.peak_abs_v <= 117.0
    assert ifsmc.tv_vq <= smc.tv_vq / 20


def test_anti_windup_holds_at_the_inverter_limit_and_unwinds():
    k_i, ts, lim, v_max = 300.0, 1e-3, 40.0, 150.0
    # saturated, sigma < 0 (behind): the increment +k_i ts |sigma| would deepen v_q > 0
    assert integral_step(10.0, -1.0, 0.0, 160.0, k_i, ts, lim, v_max) == 10.0
    # the same below the limit: it integrates
    assert integral_step(10.0, -1.0, 0.0, 140.0, k_i, ts, lim, v_max) == pytest.approx(10.3)
    # saturated but sigma turned: it unwinds at once
    assert integral_step(10.0, 1.0, 0.0, 160.0, k_i, ts, lim, v_max) == pytest.approx(9.7)
    # |v_dq| counts, not v_q alone
    assert integral_step(10.0, -1.0, -100.0, 120.0, k_i, ts, lim, v_max) == 10.0
    # bounded whatever sigma
    u = 0.0
    for _ in range(10_000):
        u = integral_step(u, -5.0, 0.0, 100.0, k_i, ts, lim, v_max)
    assert u == lim


def test_integral_stays_bounded_when_the_inverter_cannot_follow():
    # a 100 V inverter: the cruise needs ~117 V, the chair falls behind during it. With the
    # anti-windup the integral holds at the limit instead of winding up towards its bound:
    # the commands stay nearer the limit and the chair is back on its reference at the stop
    def commands(v_inverter: float) -> tuple[float, float, bool]:
        scn = with_kind(paper(v_bus_limit=100.0), "ifsmc", v_inverter=v_inverter)
        v_q: list[float] = []
        err: list[float] = []
        res = offline.run(scn, lambda rec: (v_q.append(rec.cmd.v_q[0]), err.append(
            abs(rec.truth.wheel_angle[0] - rec.ref0[0][0]) * scn.params.R)))
        return max(v_q), err[-1], res.drive.fault_k is None
    held_v, held_e, held_ok = commands(100.0)
    wound_v, wound_e, wound_ok = commands(1e6)  # no anti-windup in effect
    assert held_ok and wound_ok
    # measured: 122.7 V held against 164.2 V wound up; 7 mm left at the stop against 382 mm
    assert held_v < 130.0 < wound_v
    assert held_e < wound_e / 10


def test_ifsmc_validation_names_field_value_and_range():
    with pytest.raises(ControllerError, match="integral_gain.*-1"):
        ControllerParams(kind="ifsmc", integral_gain=-1.0)
    with pytest.raises(ControllerError, match="v_inverter"):
        ControllerParams(v_inverter=0.0)
    with pytest.raises(ControllerError, match="ifsmc_u_max"):
        ControllerParams(ifsmc_u_max=float("nan"))


def test_batch_equals_the_scalar_core_with_ifsmc_lanes():
    base = short()
    p = base.params
    scns = [
        short(controller={"kind": "ifsmc"}),
        short(controller={"kind": "fsmc"}),
        short(controller={"kind": "smc"}),
        dataclasses.replace(short(controller={"kind": "ifsmc"}),
                            params=p.replace(phi_f=0.85 * p.phi_f, L_q=0.9 * p.L_q)),
        short(controller={"kind": "ifsmc", "integral_gain": 50.0, "ifsmc_u_max": 12.0}),
        # the inverter saturates in the cruise: the anti-windup branch runs
        short(controller={"kind": "ifsmc"}, plant={"v_bus_limit": 60.0}),
        short(controller={"kind": "ifsmc", "v_inverter": 60.0}, plant={"v_bus_limit": 60.0}),
    ]
    want = [run_one(s) for s in scns]
    got = _batched(scns)  # one mixed batch: ifsmc lanes beside fsmc and smc ones
    for g, w in zip(got, want):
        assert g is not None
        assert_same(g, w)
    assert len({w.max_abs_e_m for w in want}) == len(want)
    assert want[5].peak_abs_v == 60.0 and want[5].max_abs_e_m != want[6].max_abs_e_m
    assert run_batch(scns, workers=1) == want


def test_vector_integral_step_is_the_scalar_bit_for_bit():
    rng = np.random.default_rng(3)
    n = 2000
    u, s = rng.normal(0, 30, n), rng.normal(0, 2, n)
    vd, vq = rng.normal(0, 60, n), rng.normal(0, 120, n)
    got = vector.integral_step(u, s, vd, vq, 300.0, 1e-3, 40.0, 150.0)
    want = [integral_step(*a, 300.0, 1e-3, 40.0, 150.0) for a in zip(u, s, vd, vq)]
    assert got.tolist() == want


# --- the discrete-time analysis against the simulation ----------------------------------
def test_linearised_map_predicts_the_growth_of_a_small_perturbation():
    p = EPWParams()
    for ts in (0.0015, 0.002):
        loop = SampledLoop(p, p, ControllerParams(), ts)
        x = loop.fixed_point()
        jac = loop.jacobian(x)
        ev, vec = np.linalg.eig(jac)
        i = int(np.argmax(np.abs(ev)))
        dx = 1e-6 * np.real(vec[:, i] / np.abs(vec[:, i]).max()) * loop._scale()
        y = x + dx
        n = 200
        for _ in range(n):
            y = loop.step(y)
        lin = np.linalg.matrix_power(jac, n) @ dx
        assert np.linalg.norm(y - x) == pytest.approx(np.linalg.norm(lin), rel=0.05)


def test_the_2ms_anomaly_is_a_linear_instability_window():
    # the simulator's plant (RK4, 2 sub-steps): stable at 1.5, unstable at 2, stable again
    # at 3, unstable at 3.5 ms, as the ts_sweep campaign found; the converged plant stays
    # unstable from 2 ms on
    p = EPWParams()
    rho = {ts: SampledLoop(p, p, ControllerParams(), ts).spectral_radius()
           for ts in (0.0015, 0.002, 0.003, 0.0035)}
    assert rho[0.0015] < 1.0 < rho[0.002] and rho[0.003] < 1.0 < rho[0.0035]
    assert SampledLoop(p, p, ControllerParams(), 0.003, substeps=64).spectral_radius() > 1.0
    # and the simulation: at 2 ms the grade's cruise oscillates, at 1.5 ms it does not
    m15, m20 = run_one(paper(ts=0.0015)), run_one(paper(ts=0.002))
    assert m20.tv_vq > 10 * m15.tv_vq and m20.max_abs_e_m > 10 * m15.max_abs_e_m


def test_the_cruise_voltage_is_the_steady_state_of_the_paper_run(paper_run):
    """The steady state that holds 2.3 m/s on the paper's 10 % grade is where the paper run
    sits on the grade before the turn (i_d = 0: the law keeps it), and its voltages are
    the d-q machine's at that current: v_d = -ω_e L_q i_q, v_q = R_s i_q + ω_e φ_f."""
    p = EPWParams()
    cv = cruise_voltage(p, Cruise(2.3, 0.10))
    w_e = p.P / (p.gear_ratio * p.R) * 2.3
    assert cv.v_d == pytest.approx(-w_e * p.L_q * cv.i_q, rel=1e-9)
    assert cv.v_q == pytest.approx(p.R_s * cv.i_q + w_e * p.phi_f, rel=1e-9)
    run = paper_run("fsmc")
    k = int(np.searchsorted(run.t, 6.0))  # cruise on the full grade, before the turn
    assert run.vel[k] == pytest.approx([2.3, 2.3], abs=1e-6)
    assert run.i_q[k] == pytest.approx([cv.i_q, cv.i_q], rel=1e-4)
    assert run.v_mag[k] == pytest.approx([cv.magnitude, cv.magnitude], rel=1e-5)
    # a heavier draw on a steeper grade needs more, a lighter one less
    assert cruise_voltage(p.replace(M=1.2 * p.M), Cruise(2.3, 0.15)).magnitude > cv.magnitude
    assert cruise_voltage(p.replace(M=0.8 * p.M), Cruise(2.3, 0.05)).magnitude < cv.magnitude
