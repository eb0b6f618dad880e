"""The typical drive's estimator and delay options: the wheel observer against an analytic
motion, the predictor's error feedback against a flux error, the d-current feedback, their
validation, the batch and default paths unchanged, and the sampled loop's ρ < 1 over the
L_q range with the typical drive's gains."""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from pathlib import Path

import numpy as np
import pytest
from test_batch import _batched, assert_same, short

from epw_controller.discrete import Cruise, SampledLoop
from epw_controller.observer import WheelObserver, observer_gains
from epw_controller.smc import (
    Command,
    ControllerError,
    ControllerParams,
    Measurement,
    SlidingModeController,
    predict_currents,
)
from epw_plant.params import EPWParams
from epw_plant.pmsm import PMSM
from epw_sim.batch import run_one

TS = 1e-3
# campaigns/typical_drive.yaml's controller section
TYPICAL = dict(kind="ifsmc", delay_compensation=1, observer_bandwidth=100.0,
               ifsmc_u_max=12.0, integral_gain=100.0, ifsmc_id_gain=10.0)


@pytest.mark.parametrize("bw", [50.0, 100.0, 400.0])
def test_observer_gains_place_a_triple_pole(bw):
    l1, l2, l3 = observer_gains(bw, TS)
    f = np.array([[1.0, TS, 0.5 * TS * TS], [0.0, 1.0, TS], [0.0, 0.0, 1.0]])
    err = (np.eye(3) - np.outer([l1, l2, l3], [1.0, 0.0, 0.0])) @ f
    np.testing.assert_allclose(np.poly(err), np.poly([math.exp(-bw * TS)] * 3), atol=1e-9)


def test_observer_tracks_an_analytic_motion_through_encoder_counts():
    # S(t) = v0 t + a0 t²/2 + A sin(ω t) per wheel, the q current the law's model needs for
    # it plus a constant unmodelled torque (a slope): the observer, fed positions quantised
    # to 3.2 µm counts, finds speed and acceleration; the differentiator's acceleration
    # steps by a count / Ts² = 3.2 m/s²
    p = EPWParams()
    a, b, c, kt = p.a, p.b, p.c, p.R * p.P * p.phi_f
    obs = WheelObserver(a, b, c, kt, 100.0, TS)
    q = 2 * math.pi * p.R * p.gear_ratio / 10000  # rim per count (m)
    v0, a0, amp, om = (1.0, 0.8), (0.3, 0.2), (0.02, 0.01), (6.0, 9.0)
    tau = (4.0, 3.0)  # N·m equivalent of eq. (20)'s right-hand side, unmodelled

    def truth(t, w):
        s = v0[w] * t + 0.5 * a0[w] * t * t + amp[w] * math.sin(om[w] * t)
        v = v0[w] + a0[w] * t + amp[w] * om[w] * math.cos(om[w] * t)
        acc = a0[w] - amp[w] * om[w] ** 2 * math.sin(om[w] * t)
        return s, v, acc

    errs_v, errs_a = [], []
    for k in range(3000):
        t = k * TS
        (s_r, v_r, a_r), (s_l, v_l, a_l) = truth(t, 0), truth(t, 1)
        i_r = (a * a_r + b * a_l + c * v_r + tau[0]) / kt
        i_l = (a * a_l + b * a_r + c * v_l + tau[1]) / kt
        counts = (math.floor(s_r / q) * q, math.floor(s_l / q) * q)
        v_hat, a_hat = obs.update(counts, (v_r, v_l), (i_r, i_l), (a_r, a_l))
        if t > 0.1:  # after the triple pole's transient (e^-10)
            errs_v += [v_hat[0] - v_r, v_hat[1] - v_l]
            errs_a += [a_hat[0] - a_r, a_hat[1] - a_l]
    assert max(map(abs, errs_v)) < 2e-3  # m/s: below one count per sample (3.2 mm/s)
    assert max(map(abs, errs_a)) < 0.1  # m/s²: the slope's torque found, 30x below a count
    # the unmodelled torque is in the disturbance state (d = -A⁻¹ τ)
    d = obs.state[2], obs.state[5]
    det = a * a - b * b
    want = (-(a * tau[0] - b * tau[1]) / det, -(a * tau[1] - b * tau[0]) / det)
    assert d == pytest.approx(want, rel=0.02)


def test_delay_correction_learns_the_nominal_motors_flux_error():
    # the plant's motor has 15 % less flux than the law's: the predictor's one-sample
    # prediction misses by the same amount every sample, and the corrected one does not
    p = EPWParams()
    true = PMSM.from_params(dataclasses.replace(p, phi_f=0.85 * p.phi_f))
    w_e, v = 1800.0, (-10.0, 95.0)
    cmd = Command((v[0], v[0]), (v[1], v[1]), (0.0, 0.0))
    misses = {}
    for kc in (0.0, 0.2):
        ctl = SlidingModeController(p, ControllerParams(delay_compensation=1,
                                                        delay_correction=kc), TS)
        omega = w_e / (ctl._pw * p.R)
        i = (0.0, 1.0)
        for _ in range(100):
            ctl._sent = deque([cmd])  # the command in flight
            pred = ctl.predicted(Measurement((0.0, 0.0), (omega, omega), (i[0], i[0]),
                                             (i[1], i[1])))
            i = predict_currents(true, i[0], i[1], w_e, [v], TS)  # what the plant reaches
        misses[kc] = abs(pred.i_q[0] - i[1]) + abs(pred.i_d[0] - i[0])
    assert misses[0.0] > 0.05  # A
    assert misses[0.2] < 1e-3 * misses[0.0]


def test_validation_names_field_value_and_range():
    with pytest.raises(ControllerError, match="observer_bandwidth=-1"):
        ControllerParams(observer_bandwidth=-1.0)
    with pytest.raises(ControllerError, match="accel_filter_tau=0.002.*observer"):
        ControllerParams(observer_bandwidth=100.0, accel_filter_tau=0.002)
    with pytest.raises(ControllerError, match="delay_correction=1.5"):
        ControllerParams(delay_correction=1.5)
    with pytest.raises(ControllerError, match="ifsmc_decoupling"):
        ControllerParams(ifsmc_decoupling=float("nan"))
    with pytest.raises(ControllerError, match="ifsmc_id_gain=-2"):
        ControllerParams(ifsmc_id_gain=-2.0)


def test_the_ifsmc_options_leave_fsmc_and_smc_alone():
    for kind in ("fsmc", "smc"):
        plain = run_one(short(controller={"kind": kind}))
        opts = run_one(short(controller={"kind": kind, "ifsmc_decoupling": 0.5,
                                         "ifsmc_id_gain": 10.0}))
        assert plain == opts


def test_batch_takes_the_ifsmc_d_axis_options_bit_for_bit():
    scns = [short(controller={"kind": "ifsmc", "ifsmc_id_gain": 10.0}),
            short(controller={"kind": "ifsmc", "ifsmc_decoupling": 0.6}),
            short(controller={"kind": "fsmc", "ifsmc_id_gain": 10.0}),
            short(controller={"kind": "ifsmc"})]
    want = [run_one(s) for s in scns]
    for g, w in zip(_batched(scns), want):
        assert g is not None
        assert_same(g, w)
    assert want[0].max_abs_e_m != want[3].max_abs_e_m != want[1].max_abs_e_m


def test_typical_drive_gains_are_stable_over_the_lq_range():
    # one sample of delay, the wheel observer and the d-current feedback: ρ < 1 from 0.8 to
    # 1.2 of the nominal L_q (and with φ_f 0.85 or 1.15, where the predictor's back-EMF is
    # wrong); with the differentiator's gains the small-L_q plant is unstable
    p = EPWParams()
    ctl = ControllerParams(**TYPICAL)  # type: ignore[arg-type]
    for lq in (0.8, 0.9, 1.0, 1.1, 1.2):
        for phi in (0.85, 1.0, 1.15):
            plant = dataclasses.replace(p, L_q=lq * p.L_q, phi_f=phi * p.phi_f)
            rho = SampledLoop(plant, p, ctl, TS, Cruise(2.3, 0.1), delay=1).spectral_radius()
            assert rho < 0.995, (lq, phi, rho)
    old = ControllerParams(kind="ifsmc", delay_compensation=1, accel_filter_tau=0.002,
                           ifsmc_u_max=6.0, integral_gain=100.0)
    plant = dataclasses.replace(p, L_q=0.8 * p.L_q)
    assert SampledLoop(plant, p, old, TS, Cruise(2.3, 0.1), delay=1).spectral_radius() > 1.0


def test_the_typical_drive_scenario_is_the_campaigns_fixed_section():
    import yaml
    root = Path(__file__).resolve().parents[1]
    spec = yaml.safe_load((root / "campaigns" / "typical_drive.yaml").read_text())["fixed"]
    scn = yaml.safe_load((root / "scenarios" / "typical_drive.yaml").read_text())
    assert scn == spec
    assert {k: spec["controller"][k] for k in TYPICAL if k != "kind"} == {
        k: v for k, v in TYPICAL.items() if k != "kind"}
