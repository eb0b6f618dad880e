"""Reference trajectory, steering shaper and electronic differential."""

from __future__ import annotations

import math

import numpy as np
import pytest

from epw_plant.params import EPWParams
from epw_trajectory.differential import ReferenceGenerator
from epw_trajectory.quintic import CentreProfile, TrajectoryError
from epw_trajectory.steering import SteeringParams, SteeringShaper


def test_three_phase_profile_meets_the_paper_numbers():
    prof = CentreProfile()
    assert prof.t_accel == pytest.approx(11.5 - 17.8 / 2.3)
    t = np.linspace(0, 11.5, 23001)
    s = np.array([prof.sample(x) for x in t])
    assert s[0, 0] == 0.0 and s[-1, 0] == pytest.approx(17.8, abs=1e-12)
    assert s[:, 1].max() == pytest.approx(2.3, abs=1e-12)
    assert s[-1, 1] == pytest.approx(0.0, abs=1e-12)
    # each phase is a quintic through its end conditions: check derivatives numerically
    h = t[1] - t[0]
    assert np.abs(np.gradient(s[:, 0], h) - s[:, 1]).max() < 1e-3
    assert np.abs(np.gradient(s[:, 1], h) - s[:, 2]).max() < 1e-3


@pytest.mark.parametrize("tj", [11.5 - 17.8 / 2.3, 17.8 / 2.3])
def test_position_velocity_acceleration_continuous_at_junctions(tj):
    prof = CentreProfile()
    eps = 1e-9
    before, after = prof.sample(tj - eps), prof.sample(tj + eps)
    for i in range(3):
        assert before[i] == pytest.approx(after[i], abs=1e-7)


def test_infeasible_cruise_speed_is_named():
    with pytest.raises(TrajectoryError, match="cruise_speed=1.0"):
        CentreProfile(cruise_speed=1.0)


def test_differential_ratio_and_sign():
    p = EPWParams()
    delta = 0.2
    gen = ReferenceGenerator(CentreProfile(), SteeringParams(), p.L, p.l, 1e-3)
    for _ in range(6000):
        r0, _ = gen.step(delta)
    vr, vl = r0.velocity
    w_v = 0.5 * (vr + vl)
    k_ed = (p.L / 2) * math.tan(gen.delta) / p.l
    assert vr == pytest.approx(w_v * (1 + k_ed), rel=1e-9)
    assert vl == pytest.approx(w_v * (1 - k_ed), rel=1e-9)
    assert vr > vl  # δ > 0 turns left: the right wheel is outer


def test_wheel_positions_are_integrals_of_their_velocities():
    p = EPWParams()
    gen = ReferenceGenerator(CentreProfile(), SteeringParams(), p.L, p.l, 1e-3)
    pos, vel = [], []
    for k in range(11500):
        delta = 0.3 * math.sin(k * 1e-3)
        r0, _ = gen.step(delta)
        pos.append(r0.position)
        vel.append(r0.velocity)
    pos, vel = np.array(pos), np.array(vel)
    integ = np.concatenate([[[0, 0]], np.cumsum(0.5 * (vel[1:] + vel[:-1]) * 1e-3, axis=0)])
    assert np.abs(integ - pos).max() < 1e-5


def test_steering_rate_limit_and_settling():
    sh = SteeringShaper(SteeringParams(rate_max=0.5, omega_n=20.0), 1e-3)
    us, ds = [], []
    for _ in range(3000):
        us.append(sh.command(0.4))
        sh.advance()
        ds.append(sh.delta)
    assert np.abs(np.diff(us)).max() <= 0.5e-3 + 1e-15
    assert ds[-1] == pytest.approx(0.4, abs=1e-9)
    assert max(ds) <= 0.4 + 1e-12  # critically damped: no overshoot
