"""Physics of the plant: validation, equilibria, energy, accuracy of the integrator."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from epw_core.signals import PiecewiseLinear
from epw_plant.integrator import IntegratorError, PlantStepper, limit_voltage
from epw_plant.model import PlantModel, dynamics, rates
from epw_plant.params import EPWParams, ParameterError
from epw_plant.pmsm import PMSM, torque


@pytest.mark.parametrize("name", ["M", "J", "J_w", "J_a", "R_s", "L_d", "L_q", "R", "gear_ratio"])
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_non_positive_parameter_names_field_value_rule(name, value):
    with pytest.raises(ValueError) as exc:
        EPWParams().replace(**{name: value})
    msg = str(exc.value)
    assert name in msg and repr(value) in msg and "> 0" in msg


def test_unknown_parameter_and_yaml_overrides(tmp_path):
    with pytest.raises(ParameterError, match="unknown parameter.*Rs"):
        EPWParams().replace(Rs=1.0)
    f = tmp_path / "p.yaml"
    f.write_text("R_s: 3.0\nM: 100\n")
    p = EPWParams.from_yaml(f)
    assert (p.R_s, p.M, p.L_d) == (3.0, 100, EPWParams().L_d)
    with pytest.raises(ParameterError, match="cannot read"):
        EPWParams.from_yaml(tmp_path / "missing.yaml")


def test_table1_derived_coefficients():
    p = EPWParams()
    s, R = 0.03, 0.17
    a = 0.0008 / s + s * (0.0289 + (210 / 4 + 2) * R**2 + (R / 0.57) ** 2 * 16.08)
    assert p.a == pytest.approx(a, rel=1e-12)
    assert p.b == pytest.approx(s * R**2 * (210 / 4 - 16.08 / 0.57**2), rel=1e-12)
    assert p.c == pytest.approx(0.00005 / s + s * 0.008, rel=1e-12)


def test_rest_on_flat_ground_stays_at_rest():
    st = PlantStepper(PlantModel(), 1e-3, 2)
    for _ in range(1000):
        st.step([0.0, 0.0, 0.0, 0.0])
    assert st.y == [0.0] * 11


def test_holding_on_ten_percent_grade_needs_the_analytic_current():
    p = EPWParams()
    grade = 0.10
    # independent of the code: the chair's weight component per wheel through the gear
    force = (p.M / 2 + p.m_w) * p.g * math.sin(math.atan(grade))
    i_hold = force * p.R * p.gear_ratio / (p.P * p.phi_f)
    assert p.holding_current(grade) == pytest.approx(i_hold, rel=1e-12)
    assert 2.0 < i_hold < 2.4
    m = PlantModel(grade=PiecewiseLinear((0.0,), (grade,)))
    x0 = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, i_hold, i_hold]
    u = [0.0, 0.0, p.R_s * i_hold, p.R_s * i_hold]
    assert max(abs(v) for v in dynamics(0.0, x0, u, m)) < 1e-12
    st = PlantStepper(m, 1e-3, 2, x0=x0)
    for _ in range(2000):
        st.step(u)
    assert max(abs(v) for v in st.x[:4]) < 1e-12
    # 1 % less current and the chair rolls back
    x_weak = x0[:6] + [0.99 * i_hold, 0.99 * i_hold]
    st = PlantStepper(m, 1e-3, 2, x0=x_weak)
    for _ in range(1000):
        st.step([0.0, 0.0, p.R_s * 0.99 * i_hold, p.R_s * 0.99 * i_hold])
    assert st.x[0] < -1e-4 and st.x[2] < -1e-4


def test_torque_is_power_invariant_dq():
    p = EPWParams()
    # no 3/2 factor: Cem·Ω equals the electrical power converted, P Ω (φ_f i_q + ΔL i_d i_q)
    assert torque(PMSM.from_params(p), 0.0, 2.0) == pytest.approx(p.P * p.phi_f * 2.0)


def test_energy_balance_on_the_paper_scenario(paper_run):
    run = paper_run("fsmc")
    audit = run.res.audit
    assert audit.e_in > 1000.0
    assert audit.relative_residual < 1e-4
    # every term is physical: losses positive, the chair gained height
    assert audit.e_copper > 0 and audit.e_friction > 0 and audit.w_gravity > 0


def test_energy_balance_catches_a_missing_term(paper_run):
    audit = dataclasses.replace(paper_run("fsmc").res.audit, e_friction=0.0)
    assert audit.relative_residual > 1e-2


def test_positions_match_dop853_on_the_same_held_voltages(paper_run):
    run = paper_run("fsmc")
    scn = run.scn
    m = PlantModel(scn.params, scn.inertia_scale, scn.grade)
    ts = scn.ts
    x = np.zeros(8)
    worst = 0.0
    for k, rec in enumerate(run.recs[:-1]):
        u = (rec.applied.v_d[0], rec.applied.v_d[1], rec.applied.v_q[0], rec.applied.v_q[1])
        sol = solve_ivp(
            lambda t, y, u=u: dynamics(t, y, u, m),
            (k * ts, (k + 1) * ts),
            x,
            method="DOP853",
            rtol=1e-10,
            atol=1e-12,
        )
        x = sol.y[:, -1]
        nxt = run.recs[k + 1].out.wheel_angle
        worst = max(worst, abs(nxt[0] * scn.params.R - x[0]), abs(nxt[1] * scn.params.R - x[2]))
    assert worst < 1e-6


def test_inertia_scale_changes_the_acceleration_only_through_je():
    base = PlantModel()
    half = PlantModel(inertia_scale=0.5)
    x = [0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0]
    u = [0.0, 0.0, 30.0, 30.0]
    d0 = dynamics(0.0, x, u, base)
    d1 = dynamics(0.0, x, u, half)
    assert d1[1] == pytest.approx(2 * d0[1], rel=1e-12)
    assert d1[4:] == d0[4:]
    with pytest.raises(ParameterError, match="inertia_scale"):
        PlantModel(inertia_scale=0.0)


def test_voltage_limit_scales_magnitude_and_reports_saturation():
    assert limit_voltage(3.0, 4.0, None) == (3.0, 4.0, 5.0, False)
    vd, vq, mag, sat = limit_voltage(30.0, 40.0, 10.0)
    assert sat and mag == 10.0 and math.hypot(vd, vq) == pytest.approx(10.0)
    assert vd / vq == pytest.approx(0.75)
    st = PlantStepper(PlantModel(), 1e-3, 1, v_bus_limit=10.0)
    applied, mags, sat = st.step([0.0, 0.0, 50.0, 5.0])
    assert sat and mags == (10.0, 5.0) and applied[2] == 10.0


@pytest.mark.parametrize("bad", [0.0, -1e-3, math.nan, math.inf])
def test_bad_time_step_is_rejected(bad):
    with pytest.raises(IntegratorError, match="time step"):
        PlantStepper(PlantModel(), bad, 2)


def test_pose_turns_with_reps103_sign():
    m = PlantModel()
    # right wheel faster: counter-clockwise (left turn), heading and y grow positive
    y = [0.0, 1.2, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.3]
    d = rates(0.0, y, (0.0, 0.0, 0.0, 0.0), m)
    assert d[10] == pytest.approx(0.2 / 0.57)
    assert d[8] == pytest.approx(1.1 * math.cos(0.3)) and d[9] > 0
