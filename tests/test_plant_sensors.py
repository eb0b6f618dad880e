"""The drive's sensors and delay (epw_plant/sensors.py) alone and inside the plant."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from epw_controller.smc import predict_currents
from epw_core.errors import EpwError
from epw_core.scenario_file import ScenarioError, load_file
from epw_plant.config import PlantConfig
from epw_plant.model import PlantModel
from epw_plant.params import EPWParams
from epw_plant.plant import Plant
from epw_plant.pmsm import PMSM
from epw_plant.sensors import (
    CommandDelay,
    SensorError,
    SensorModel,
    SensorParams,
    to_dq,
    to_phases,
)
from epw_sim.offline import run
from epw_sim.scenario import load_scenario

P = EPWParams()
TS = 1e-3


def test_off_by_default_everywhere():
    sp = SensorParams()
    assert not sp.measuring and sp.delay_samples == 0
    assert PlantConfig.from_file(load_file()).sensors == sp
    plant, _ = PlantConfig.from_file(load_file()).build()
    assert plant.sensors is None and plant.delay is None


@pytest.mark.parametrize("field, value, needle", [
    ("encoder_lines", -1, "sensors encoder_lines=-1: must be an integer in [0, 1e+07]"),
    ("encoder_lines", 2.5, "sensors encoder_lines=2.5: must be an integer"),
    ("current_noise", -0.1, "sensors current_noise=-0.1: must be a finite number >= 0 A"),
    ("current_offset_b", math.nan, "sensors current_offset_b=nan: must be a finite number in "
                                   "[-100, 100] A"),
    ("delay_samples", True, "sensors delay_samples=True: must be an integer in [0, 1000]"),
    ("seed", -3, "sensors seed=-3"),
])
def test_bad_values_name_field_value_and_range(field, value, needle):
    with pytest.raises(SensorError) as err:
        SensorParams(**{field: value})
    assert needle in str(err.value) and isinstance(err.value, EpwError)


def test_the_scenario_section_is_checked(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("sensors: {encoder_line: 2500}\n")
    with pytest.raises(ScenarioError, match="scenario sensors: unknown key 'encoder_line'"):
        PlantConfig.from_file(load_file(path))
    path.write_text("sensors: {encoder_lines: -5}\n")
    with pytest.raises(ScenarioError, match="sensors encoder_lines=-5: must be an integer"):
        PlantConfig.from_file(load_file(path))
    path.write_text("sensors: {encoder_lines: 2500, delay_samples: 1, seed: 7}\n")
    sp = PlantConfig.from_file(load_file(path)).sensors
    assert (sp.encoder_lines, sp.delay_samples, sp.seed, sp.current_noise) == (2500, 1, 7, 0.0)


def test_encoder_counts_quadrature_on_the_motor_shaft():
    m = SensorModel(SensorParams(encoder_lines=2500), P.P, P.gear_ratio, TS)
    count = 2 * math.pi / 10_000  # x4 quadrature: 10,000 counts per motor revolution
    assert m.count == pytest.approx(count, rel=1e-15)
    first = m.measure((0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
    assert first.rotor_angle == (0.0, 0.0) and first.rotor_speed == (0.0, 0.0)
    # 3.7 and 12.2 counts later: floor, speed = whole counts / ts
    th = (3.7 * count, -12.2 * count)
    got = m.measure(th, (99.0, 99.0), (0.0, 0.0), (0.0, 0.0))
    assert got.rotor_angle == pytest.approx((3 * count, -13 * count), rel=1e-12)
    assert got.rotor_speed == pytest.approx((3 * count / TS, -13 * count / TS), rel=1e-12)
    # the wheel turns σ times the motor (gear between them)
    assert got.wheel_angle == pytest.approx((3 * count * 0.03, -13 * count * 0.03), rel=1e-12)
    assert got.wheel_speed == pytest.approx((3 * count * 0.03 / TS, -13 * count * 0.03 / TS),
                                            rel=1e-12)
    # an angle within the same count: speed 0
    assert m.measure((3.9 * count, -12.9 * count), (0, 0), (0, 0), (0, 0)).rotor_speed == (0, 0)


def test_the_encoder_speed_is_the_mean_over_the_sample():
    """A constant true speed: the measured speed averages to it (only the count's rounding
    differs sample to sample), and its error never exceeds one count per sample."""
    m = SensorModel(SensorParams(encoder_lines=2500), P.P, P.gear_ratio, TS)
    omega = 1234.5678  # rad/s at the motor (about 11,800 rpm)
    speeds = [m.measure((omega * k * TS,) * 2, (omega,) * 2, (0, 0), (0, 0)).rotor_speed[0]
              for k in range(1001)]
    assert abs(np.mean(speeds[1:]) - omega) < m.count / TS / 1000 * 1.01
    assert max(abs(s - omega) for s in speeds[1:]) < m.count / TS


def test_phase_transforms_are_power_invariant_inverses():
    rng = np.random.default_rng(3)
    for i_d, i_q, th in rng.normal(size=(20, 3)) * (2.0, 3.0, 10.0):
        a, b, c = to_phases(i_d, i_q, th)
        assert a + b + c == pytest.approx(0.0, abs=1e-12)
        assert a * a + b * b + c * c == pytest.approx(i_d * i_d + i_q * i_q, rel=1e-12)
        assert to_dq(a, b, c, th) == pytest.approx((i_d, i_q), abs=1e-12)
        # a common error of the three sensors drops out
        assert to_dq(a + 0.3, b + 0.3, c + 0.3, th) == pytest.approx((i_d, i_q), abs=1e-12)


def test_phase_offset_is_a_ripple_at_the_electrical_angle():
    """An offset on phase a only: in the stator frame the vector sqrt(2/3)·(o, 0) (power
    invariant); in d-q it turns backwards with the electrical angle θ_e = P θ_m."""
    o = 0.05
    m = SensorModel(SensorParams(current_offset_a=o), P.P, P.gear_ratio, TS)
    for th_m in (0.0, 0.3, 1.1, -2.0):
        got = m.measure((th_m, th_m), (0, 0), (1.0, 1.0), (2.0, 2.0))
        th = P.P * th_m
        alpha = math.sqrt(2.0 / 3.0) * o  # Clarke of (o, 0, 0): α only
        assert got.i_d[0] == pytest.approx(1.0 + alpha * math.cos(th), abs=1e-12)
        assert got.i_q[0] == pytest.approx(2.0 - alpha * math.sin(th), abs=1e-12)


def test_noise_is_sigma_per_axis_and_seeded():
    sp = SensorParams(current_noise=0.02, seed=11)
    m = SensorModel(sp, P.P, P.gear_ratio, TS)
    d = np.array([m.measure((k * 0.37,) * 2, (0, 0), (0.0, 0.0), (1.0, 1.0)).i_d
                  for k in range(20000)])
    assert d.mean() == pytest.approx(0.0, abs=4 * 0.02 / math.sqrt(20000))
    assert d.std() == pytest.approx(0.02, rel=0.03)  # 3 sensors, σ each -> σ on d and q
    again = SensorModel(sp, P.P, P.gear_ratio, TS)
    first = SensorModel(sp, P.P, P.gear_ratio, TS).measure((0, 0), (0, 0), (0, 0), (1, 1))
    assert again.measure((0, 0), (0, 0), (0, 0), (1, 1)) == first
    other = SensorModel(dataclasses.replace(sp, seed=12), P.P, P.gear_ratio, TS)
    assert other.measure((0, 0), (0, 0), (0, 0), (1, 1)) != first


def test_delay_queue():
    d = CommandDelay(2, (0.0, 0.0))
    assert d.peek((1.0, 1.0)) == (0.0, 0.0)
    assert [d.push((float(k), -float(k))) for k in range(1, 5)] == [
        (0.0, 0.0), (0.0, 0.0), (1.0, -1.0), (2.0, -2.0)]
    assert d.peek((9.0, 9.0)) == (3.0, -3.0)
    assert CommandDelay(0, (0.0,)).push((5.0,)) == (5.0,)


def test_the_plant_applies_the_previous_command_then_the_inverter_limit():
    """Delay then limit: the command of sample k, limited, acts over [t_k+1, t_k+2], and the
    state equals an undelayed plant fed the shifted commands."""
    model = PlantModel(P)
    late = Plant(model, TS, 2, 50.0, sensors=SensorParams(delay_samples=1))
    ref = Plant(model, TS, 2, 50.0)
    assert late.preview((0, 0), (99, 99)).v_q == (0.0, 0.0)
    a0 = late.step((0.0, 0.0), (30.0, 20.0))
    assert a0.v_q == (0.0, 0.0) and not a0.saturated
    ref.step((0.0, 0.0), (0.0, 0.0))
    a1 = late.step((1.0, -1.0), (80.0, 10.0))
    assert a1.v_q == (30.0, 20.0)
    ref.step((0.0, 0.0), (30.0, 20.0))
    assert late.preview((0, 0), (0, 0)).saturated  # 80 V > 50 V, due next
    a2 = late.step((0.0, 0.0), (5.0, 5.0))
    k = 50.0 / math.hypot(1.0, 80.0)
    assert a2.saturated and a2.v_q[0] == pytest.approx(80.0 * k) and a2.magnitude[0] == 50.0
    ref.step((1.0, -1.0), (80.0, 10.0))
    assert late.stepper.y == ref.stepper.y and late.saturation_count == ref.saturation_count


def test_the_plant_publishes_what_the_sensors_measure_and_keeps_the_truth():
    model = PlantModel(P)
    plant = Plant(model, TS, 2, None, sensors=SensorParams(encoder_lines=2500))
    for _ in range(30):
        plant.step((0.0, 0.0), (40.0, 40.0))
    out, truth = plant.output(), plant.truth()
    assert out.rotor_angle != truth.rotor_angle and out.pose == truth.pose
    assert abs(out.rotor_angle[0] - truth.rotor_angle[0]) < 2 * math.pi / 10_000
    assert out.wheel_angle[0] == pytest.approx(out.rotor_angle[0] * P.gear_ratio, rel=1e-12)
    assert plant.output() == out  # published twice: the same reading (once per sample)


def _run(path):
    recs = []
    run(load_scenario(path), recs.append)
    return recs


@pytest.fixture(scope="module")
def noisy_scenario(tmp_path_factory):
    path = tmp_path_factory.mktemp("s") / "s.yaml"
    path.write_text("duration: 0.3\nsensors: {encoder_lines: 2500, current_noise: 0.01, "
                    "current_offset_a: 0.02, delay_samples: 1, seed: 5}\n"
                    "controller: {delay_compensation: 1, accel_filter_tau: 0.002}\n")
    return path


def test_offline_runs_are_deterministic_in_the_seed(noisy_scenario, tmp_path):
    a, b = _run(noisy_scenario), _run(noisy_scenario)
    assert [(r.out, r.cmd, r.applied, r.truth) for r in a] == [
        (r.out, r.cmd, r.applied, r.truth) for r in b]
    other = tmp_path / "o.yaml"
    other.write_text(noisy_scenario.read_text().replace("seed: 5", "seed: 6"))
    c = _run(other)
    assert [r.out.i_q for r in a] != [r.out.i_q for r in c]
    assert [r.out.rotor_angle for r in a[:1]] == [r.out.rotor_angle for r in c[:1]]
    # the controller saw the measured values; the record keeps the truth beside them
    assert a[-1].out.i_q != a[-1].truth.i_q and a[-1].out.pose == a[-1].truth.pose
    # the delay: sample 0's command acts over [t_1, t_2]
    assert a[0].applied.v_q == (0.0, 0.0) and a[1].applied.v_q == a[0].cmd.v_q


def test_the_current_predictor_is_the_motor_ode():
    """Held voltages over two samples at a held speed (ω_e Ts = 1.8 rad): the predictor
    against scipy."""
    from scipy.integrate import solve_ivp

    m = PMSM.from_params(P)
    w_e, cmds = 1800.0, [(-20.0, 110.0), (-25.0, 112.0)]
    got = predict_currents(m, 0.01, 2.5, w_e, cmds, TS)
    y = [0.01, 2.5]
    for v_d, v_q in cmds:
        def f(_t, s, v_d=v_d, v_q=v_q):
            return [(-m.R_s * s[0] + w_e * m.L_q * s[1] + v_d) / m.L_d,
                    (-m.R_s * s[1] - w_e * (m.L_d * s[0] + m.phi_f) + v_q) / m.L_q]
        y = solve_ivp(f, (0, TS), y, method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
    assert got == pytest.approx(tuple(y), abs=1e-4)  # 8 RK4 steps a sample: 3e-5 A
