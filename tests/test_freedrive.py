"""Tests of epw_trajectory.freedrive: limits, continuity, consistency, watchdog, validation."""

from __future__ import annotations

import ast
import math
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pytest

from epw_plant.params import EPWParams
from epw_trajectory import freedrive
from epw_trajectory.differential import WheelReference
from epw_trajectory.freedrive import FreeDriveError, FreeDriveGenerator, FreeDriveParams

TS = 0.001
L = 0.57
H = L / 2
REL = 1e-9  # relative slack on the guaranteed bounds (rounding only)


def run(gen: FreeDriveGenerator, segments: Iterable[tuple[float, float, float]]) -> dict:
    """Drive ``(duration s, v, ω)`` segments; arrays of every sample, the initial one included."""
    refs: list[WheelReference] = [gen.current]
    cen: list[tuple[float, float, float, float]] = [(*gen.lin[1:], *gen.yaw[1:])]
    for dur, v, w in segments:
        for _ in range(round(dur / gen.ts)):
            now, nxt = gen.step(v, w)
            assert now is refs[-1]
            refs.append(nxt)
            cen.append((*gen.lin[1:], *gen.yaw[1:]))
    c = np.array(cen)
    return {
        "t": np.array([r.t for r in refs]),
        "pos": np.array([r.position for r in refs]),
        "vel": np.array([r.velocity for r in refs]),
        "acc": np.array([r.acceleration for r in refs]),
        "v": c[:, 0], "a": c[:, 1], "w": c[:, 2], "dw": c[:, 3],
    }


HARSH = [  # step commands far beyond every limit, reversals, turns on the spot
    (6.0, 10.0, 0.0), (3.0, -10.0, 0.0), (4.0, 0.0, 5.0), (1.0, 0.0, -5.0),
    (3.0, 10.0, 5.0), (0.4, -10.0, -5.0), (0.4, 10.0, 5.0), (2.0, 0.0, 0.0),
]


@pytest.fixture(scope="module")
def harsh() -> dict:
    return run(FreeDriveGenerator(FreeDriveParams(), L, TS), HARSH)


def random_segments(seed: int, n: int) -> list[tuple[float, float, float]]:
    rng = np.random.default_rng(seed)
    return [
        (TS * int(rng.integers(1, 400)), float(rng.uniform(-4, 4)), float(rng.uniform(-3, 3)))
        for _ in range(n)
    ]


def test_centre_limits_for_step_commands(harsh: dict) -> None:
    p = FreeDriveParams()
    jerk = np.diff(harsh["a"]) / TS
    yaw_jerk = np.diff(harsh["dw"]) / TS
    assert np.max(np.abs(harsh["v"])) <= p.v_max * (1 + REL)
    assert np.max(np.abs(harsh["a"])) <= p.accel_max * (1 + REL)
    assert np.max(np.abs(jerk)) <= p.jerk_max * (1 + REL)
    assert np.max(np.abs(harsh["w"])) <= p.omega_max * (1 + REL)
    assert np.max(np.abs(harsh["dw"])) <= p.yaw_accel_max * (1 + REL)
    assert np.max(np.abs(yaw_jerk)) <= p.yaw_jerk_max * (1 + REL)
    # the bounds are tight, not a conservative detuning: a ramp reaches the acceleration
    # limit, a reversal nearly the jerk limit, and the speed limits are reached
    assert np.max(np.abs(harsh["a"])) >= 0.995 * p.accel_max
    assert np.max(np.abs(jerk)) >= 0.9 * p.jerk_max
    assert np.max(np.abs(harsh["v"])) >= p.v_max * (1 - 1e-4)
    assert np.max(np.abs(harsh["w"])) >= p.omega_max * (1 - 1e-4)


@pytest.mark.parametrize("seed", [1, 2])
def test_wheel_limits_and_continuity(harsh: dict, seed: int) -> None:
    gen = FreeDriveGenerator(FreeDriveParams(), L, TS)
    b = gen.wheel_bounds
    for r in (harsh, run(gen, random_segments(seed, 60))):
        # |v| + (L/2)|ω| <= wheel_speed_max couples the channels: checked per wheel
        assert np.max(np.abs(r["vel"])) <= b["speed"] * (1 + REL)
        assert np.max(np.abs(r["acc"])) <= b["accel"] * (1 + REL)
        # no jump larger than (bound of the derivative) * Ts between consecutive samples
        assert np.max(np.abs(np.diff(r["pos"], axis=0))) <= b["speed"] * TS * (1 + REL)
        assert np.max(np.abs(np.diff(r["vel"], axis=0))) <= b["accel"] * TS * (1 + REL)
        assert np.max(np.abs(np.diff(r["acc"], axis=0))) <= b["jerk"] * TS * (1 + REL)
    assert b["speed"] == FreeDriveParams().wheel_speed_max


def test_steady_state_reaches_feasible_command() -> None:
    gen = FreeDriveGenerator(FreeDriveParams(), L, TS)
    r = run(gen, [(8.0, 1.2, 0.4)])
    assert gen.v == pytest.approx(1.2, abs=1e-9)
    assert gen.omega == pytest.approx(0.4, abs=1e-9)
    assert r["vel"][-1] == pytest.approx([1.2 + H * 0.4, 1.2 - H * 0.4], abs=1e-9)
    assert r["acc"][-1] == pytest.approx([0.0, 0.0], abs=1e-9)
    # monotone approach (critically damped, no overshoot)
    assert np.all(np.diff(r["v"]) >= -1e-12)
    assert np.max(r["v"]) <= 1.2 + 1e-12


def test_infeasible_command_keeps_the_arc() -> None:
    p = FreeDriveParams()
    gen = FreeDriveGenerator(p, L, TS)
    v, w = gen.limit_target(3.0, 1.0)
    assert w / v == pytest.approx(1.0 / 3.0)
    assert v + H * w == pytest.approx(p.wheel_speed_max)
    assert gen.limit_target(-9.0, 0.0) == (-p.v_max, 0.0)
    assert gen.limit_target(0.0, -9.0) == (0.0, -p.omega_max)
    run(gen, [(10.0, 3.0, 1.0)])
    assert (gen.v, gen.omega) == pytest.approx((v, w), abs=1e-9)


@pytest.mark.parametrize("w_cmd", [0.5, -0.5])
def test_signs_rep103(w_cmd: float) -> None:
    r = run(FreeDriveGenerator(FreeDriveParams(), L, TS), [(4.0, 0.8, w_cmd)])
    right_faster = r["vel"][-1, 0] > r["vel"][-1, 1]
    right_ahead = r["pos"][-1, 0] > r["pos"][-1, 1]
    assert right_faster == (w_cmd > 0) and right_ahead == (w_cmd > 0)
    assert np.all(r["vel"][1:].sum(axis=1) > 0)  # v > 0 drives forward


def test_positions_consistent_with_velocities() -> None:
    r = run(FreeDriveGenerator(FreeDriveParams(), L, TS), HARSH + random_segments(3, 40))
    v, a = r["vel"], r["acc"]
    # Hermite (corrected trapezoid) rule: exact for cubics, error O(Ts^5) per sample
    inc = TS / 2 * (v[1:] + v[:-1]) + TS**2 / 12 * (a[:-1] - a[1:])
    err = np.abs(np.cumsum(inc, axis=0) - (r["pos"][1:] - r["pos"][0]))
    assert np.max(err) < 1e-9  # m, over ~ 30 m of driving
    assert np.max(np.abs(np.diff(r["t"]) - TS)) < 1e-12


def test_watchdog_stops_the_chair() -> None:
    p = FreeDriveParams(timeout=0.3)
    gen = FreeDriveGenerator(p, L, TS, t0=10.0)
    assert gen.stale(10.0) and gen.target(10.0) == (0.0, 0.0)  # nothing received yet
    gen.command(1.5, 0.3, 10.0)
    assert gen.target(10.0) == (1.5, 0.3)
    assert gen.target(10.299) == (1.5, 0.3)  # younger than timeout: still fresh
    assert gen.stale(10.301)
    assert gen.stale(10.0 - 0.31)  # simulation restarted behind the command
    # a sender that stops after 4 s of 20 Hz commands
    for k in range(4000):
        t = gen.t
        if k % 50 == 0:
            gen.command(1.5, 0.3, t)
        gen.step_at(t)
    assert gen.v == pytest.approx(1.5, abs=1e-3) and not gen.stale(gen.t)
    t_last = 10.0 + 3.95
    speeds = []
    while gen.t < t_last + 6.0:
        gen.step_at(gen.t)
        speeds.append(gen.v)
    assert gen.stale(gen.t) and gen.target(gen.t) == (0.0, 0.0)
    assert abs(gen.v) < 1e-6 and abs(gen.omega) < 1e-6
    assert max(abs(x) for x in gen.current.velocity) < 1e-6
    assert min(speeds) >= -1e-9  # stops without rolling back
    # fresh until t_last + timeout, braking afterwards
    n_fresh = round((t_last + p.timeout - 14.0) / TS)
    assert speeds[n_fresh - 1] == pytest.approx(1.5, abs=1e-3)


@pytest.mark.parametrize(
    ("kwargs", "parts"),
    [
        ({"v_max": -1.0}, ["v_max=-1.0", "m/s", "> 0"]),
        ({"accel_max": 0}, ["accel_max=0", "> 0"]),
        ({"jerk_max": math.nan}, ["jerk_max=nan", "finite"]),
        ({"omega_max": math.inf}, ["omega_max=inf", "finite"]),
        ({"timeout": True}, ["timeout=True", "number"]),
        ({"wheel_speed_max": "2"}, ["wheel_speed_max='2'", "number"]),
    ],
)
def test_params_validation(kwargs: dict, parts: list[str]) -> None:
    with pytest.raises(FreeDriveError) as exc:
        FreeDriveParams(**kwargs)
    for part in parts:
        assert part in str(exc.value)
    assert isinstance(exc.value, ValueError)


def test_generator_and_command_validation() -> None:
    with pytest.raises(FreeDriveError, match=r"ts=0 s: must be finite and > 0"):
        FreeDriveGenerator(FreeDriveParams(), L, 0)
    with pytest.raises(FreeDriveError, match=r"track_width=nan"):
        FreeDriveGenerator(FreeDriveParams(), math.nan, TS)
    gen = FreeDriveGenerator(FreeDriveParams(), L, TS)
    before = (gen.lin, gen.yaw, gen.u, gen.k)
    with pytest.raises(FreeDriveError, match=r"command v=nan m/s: must be finite"):
        gen.step(math.nan, 0.0)
    with pytest.raises(FreeDriveError, match=r"command omega=-inf rad/s: must be finite"):
        gen.step(0.0, -math.inf)
    with pytest.raises(FreeDriveError, match=r"command t=nan s"):
        gen.command(0.0, 0.0, math.nan)
    with pytest.raises(FreeDriveError, match=r"command v=inf"):
        gen.command(math.inf, 0.0, 0.0)
    assert (gen.lin, gen.yaw, gen.u, gen.k) == before  # a rejected command changes nothing


def test_bandwidth_matches_continuous_limit() -> None:
    p = FreeDriveParams()
    rho = p.jerk_max / p.accel_max
    assert freedrive.bandwidth(p, 1e-9) == pytest.approx(math.e * rho / 2, rel=1e-6)
    assert freedrive.bandwidth(p, TS) < math.e * rho / 2


def test_default_limits_fit_a_120_V_drive() -> None:
    """Quasi-static |V| (i_d = 0, Table 1) stays below V_n along aggressive manoeuvres."""
    ep = EPWParams()
    manoeuvres = [
        [(6.0, 5.0, 0.0)],  # full speed
        [(5.0, 5.0, 0.0), (4.0, 5.0, 1.5)],  # full speed then full turn
        [(3.0, 0.0, 1.5), (6.0, 5.0, 1.5)],  # spin then full forward
        [(5.0, -5.0, 0.0), (5.0, 5.0, 0.0)],  # full reverse then full forward
        [(5.0, 5.0, 0.0)] + [(0.7, 5.0, 1.5), (0.7, 5.0, -1.5)] * 4,  # slalom
    ]
    worst = 0.0
    for segs in manoeuvres:
        r = run(FreeDriveGenerator(FreeDriveParams(), ep.L, TS), segs)
        vel, acc = r["vel"], r["acc"]
        for grade in (0.0, 0.1, -0.1):
            cem = (ep.a * acc + ep.b * acc[:, ::-1] + ep.c * vel) / ep.R - ep.slope_torque(grade)
            iq = cem / (ep.P * ep.phi_f)
            pw = ep.P * vel / (ep.gear_ratio * ep.R)
            volts = np.hypot(pw * ep.L_q * iq, ep.R_s * iq + pw * ep.phi_f)
            worst = max(worst, float(np.max(volts)))
    assert worst < ep.V_n
    assert worst > 110.0  # the check is not vacuous: the limits do use the drive


def test_core_module_does_not_import_rclpy() -> None:
    tree = ast.parse(Path(freedrive.__file__).read_text())
    names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    names += [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert not [n for n in names if n.split(".")[0] == "rclpy"]
