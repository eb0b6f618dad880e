"""The model's parts (PMSM, chassis, pose), their power balances, and the fused right-hand side
the integrator runs: bit-equal to the parts composed."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from epw_core.signals import PiecewiseLinear
from epw_plant import chassis, pmsm, pose
from epw_plant.integrator import rk4
from epw_plant.model import PlantModel, dynamics, rates, stage_rates

MODEL = PlantModel(inertia_scale=0.7, grade=PiecewiseLinear((1.0, 2.0), (0.0, 0.15)))


# The textbook spellings the fused right-hand side must equal (the oracles of its tests).
def pose_rates(v_r: float, v_l: float, heading: float, inv_track: float
               ) -> tuple[float, float, float]:
    """``(x', y', θ')`` (m/s, m/s, rad/s) at wheel speeds ``v`` (m/s) and ``heading`` (rad)."""
    v, yaw_rate = pose.twist(v_r, v_l, inv_track)
    return v * math.cos(heading), v * math.sin(heading), yaw_rate


def power_terms(t: float, x: list[float], u: list[float], m: PlantModel,
                f_brake: tuple[float, float] = (0.0, 0.0)) -> tuple[float, ...]:
    """The energy audit's powers (W) in state ``x``: ``(p_in, p_copper, p_friction, p_gravity,
    p_brake)``, both motors' input and copper loss and the chassis' terms (gravity: power
    raised against the slope; brake: power the brakes absorb)."""
    mot = m.motor
    ch = m.chassis
    v_r, v_l, i_dr, i_dl, i_qr, i_ql = x[1], x[3], x[4], x[5], x[6], x[7]
    v_dr, v_dl, v_qr, v_ql = u
    return (
        pmsm.input_power(v_dr, v_qr, i_dr, i_qr) + pmsm.input_power(v_dl, v_ql, i_dl, i_ql),
        pmsm.copper_loss(mot, i_dr, i_qr) + pmsm.copper_loss(mot, i_dl, i_ql),
        chassis.friction_power(ch, v_r, v_l),
        chassis.gravity_power(ch, chassis.slope_sine(m.grade(t)), v_r, v_l),
        chassis.brake_power(*f_brake, v_r, v_l),
    )


def _samples(n: int = 300, seed: int = 3):
    rnd = random.Random(seed)
    for _ in range(n):
        y = [rnd.uniform(-2, 2), rnd.uniform(-3, 3), rnd.uniform(-2, 2), rnd.uniform(-3, 3),
             rnd.uniform(-5, 5), rnd.uniform(-5, 5), rnd.uniform(-5, 5), rnd.uniform(-5, 5),
             rnd.uniform(-9, 9), rnd.uniform(-9, 9), rnd.uniform(-4, 4)]
        u = [rnd.uniform(-150, 150) for _ in range(4)]
        f = (rnd.uniform(-300, 300), rnd.uniform(-300, 300)) if rnd.random() < 0.5 else (0.0, 0.0)
        yield rnd.uniform(0.0, 3.0), y, u, f


def test_fused_rates_are_bit_equal_to_the_parts_composed():
    for t, y, u, f in _samples():
        got = rates(t, y, u, MODEL, (lambda *_, f=f: f) if f != (0.0, 0.0) else None)
        want = (*dynamics(t, y[:8], u, MODEL, f),
                *pose_rates(y[1], y[3], y[10], MODEL.chassis.inv_track),
                *power_terms(t, y[:8], u, MODEL, f))
        assert got == want  # exact, not approx: one model, two spellings


def test_a_stage_is_the_rates_at_the_stage_state():
    t, y, u, _ = next(_samples(1, seed=8))
    dy = [0.1 * (i + 1) for i in range(16)]
    stage = [a + 0.25 * b for a, b in zip(y, dy)]
    assert stage_rates(t, y, dy, 0.25, (u, MODEL, None)) == rates(t, stage, u, MODEL)


def test_motor_power_balances_at_every_instant():
    m = MODEL.motor
    rng = np.random.default_rng(1)
    i_d, i_q, w_e, v_d, v_q = (rng.uniform(-40, 40, 200) for _ in range(5))
    w_e *= 100.0
    di_d, di_q = pmsm.current_rates(m, i_d, i_q, w_e, v_d, v_q)
    p_in = pmsm.input_power(v_d, v_q, i_d, i_q)
    parts = (pmsm.copper_loss(m, i_d, i_q) + pmsm.magnetic_power(m, i_d, i_q, di_d, di_q)
             + pmsm.air_gap_power(m, i_d, i_q, w_e))
    np.testing.assert_allclose(parts, p_in, rtol=1e-9, atol=1e-9)
    # copper loss is R_s times the squared current, magnetic energy ½ L i² (independent forms)
    assert pmsm.copper_loss(m, 0.0, 2.0) == pytest.approx(m.R_s * 4.0)
    assert pmsm.magnetic_energy(m, 1.0, 0.0) == pytest.approx(0.5 * m.L_d)


def test_chassis_power_balances_at_every_instant():
    ch = MODEL.chassis
    rnd = random.Random(5)
    for _ in range(100):
        cem = (rnd.uniform(-2, 2), rnd.uniform(-2, 2))
        v = (rnd.uniform(-3, 3), rnd.uniform(-3, 3))
        f = (rnd.uniform(-200, 200), rnd.uniform(-200, 200))
        s = chassis.slope_sine(rnd.uniform(-0.3, 0.3))
        a_r, a_l = chassis.wheel_accelerations(ch, *cem, *v, s, *f)
        # d/dt of ½ S'ᵀ Je S' / (σ R²)
        dk = (ch.a * (v[0] * a_r + v[1] * a_l) + ch.b * (a_r * v[1] + v[0] * a_l)) / ch.energy_scale
        drive = (cem[0] * v[0] + cem[1] * v[1]) / ch.gear_radius  # Cem Ω of both motors
        out = (chassis.friction_power(ch, *v) + chassis.gravity_power(ch, s, *v)
               + chassis.brake_power(*f, *v) + dk)
        assert out == pytest.approx(drive, rel=1e-9, abs=1e-9)


def test_power_terms_take_arrays_of_samples():
    m, ch = MODEL.motor, MODEL.chassis
    rng = np.random.default_rng(2)
    i_d, i_q, v_r, v_l, grade = (rng.uniform(-3, 3, 50) for _ in range(5))
    s = chassis.slope_sine(grade)
    cases = [
        (pmsm.copper_loss(m, i_d, i_q), lambda k: pmsm.copper_loss(m, i_d[k], i_q[k])),
        (pmsm.magnetic_energy(m, i_d, i_q), lambda k: pmsm.magnetic_energy(m, i_d[k], i_q[k])),
        (pmsm.torque(m, i_d, i_q), lambda k: pmsm.torque(m, i_d[k], i_q[k])),
        (s, lambda k: chassis.slope_sine(float(grade[k]))),
        (chassis.friction_power(ch, v_r, v_l),
         lambda k: chassis.friction_power(ch, v_r[k], v_l[k])),
        (chassis.gravity_power(ch, s, v_r, v_l),
         lambda k: chassis.gravity_power(ch, s[k], v_r[k], v_l[k])),
        (chassis.kinetic_energy(ch, v_r, v_l),
         lambda k: chassis.kinetic_energy(ch, v_r[k], v_l[k])),
    ]
    for arr, one in cases:
        assert arr.shape == (50,)
        assert all(arr[k] == one(k) for k in range(50))


def test_pose_twist_and_rates_agree():
    v, w = pose.twist(1.2, 1.0, 1 / 0.57)
    dx, dy, dth = pose_rates(1.2, 1.0, 0.0, 1 / 0.57)
    assert (v, w) == (1.1, dth) and dx == v and dy == 0.0
    assert w == pytest.approx(0.2 / 0.57)


def test_rk4_integrates_the_right_hand_side_it_is_given():
    # y0' = -y0 (read), y1' = y0 (a quadrature: never read)
    def f(t, y, dy, c, k):
        y0 = y[0] if dy is None else y[0] + c * dy[0]
        return (-k * y0, y0)

    y = rk4(f, 0.0, [1.0, 0.0], 0.01, 100, 2.0)
    z = -0.02  # RK4's amplification of y' = -k y per step is its 4th-order Taylor polynomial
    assert y[0] == pytest.approx((1 + z + z * z / 2 + z**3 / 6 + z**4 / 24) ** 100, rel=1e-12)
    assert y[0] == pytest.approx(math.exp(-2.0), rel=1e-8)
    assert y[1] == pytest.approx((1 - math.exp(-2.0)) / 2.0, rel=1e-8)
