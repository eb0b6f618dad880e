"""The batched runs (epw_sim.batch) against the scalar core, run by run and term by term."""

from __future__ import annotations

import dataclasses
import math
import random

import numpy as np
import pytest

from epw_controller.smc import ControllerParams, SlidingModeController
from epw_core.signals import PiecewiseLinear
from epw_plant.drive import DriveParams, check_command, check_state
from epw_plant.integrator import limit_voltage
from epw_plant.model import PlantModel, dynamics
from epw_plant.params import EPWParams
from epw_sim.batch import RunMetrics, engine, run_batch, run_one, runner, vector
from epw_sim.scenario import Scenario, load_scenario

# 1 s with everything inside: start, cruise, stop, a steering ramp, a grade ramp
SHORT = {"duration": 1.0, "trajectory": {"duration": 1.0, "distance": 1.2},
         "steering": {"points_deg": [[0.2, 0.0], [0.5, -2.0]]},
         "grade": {"points": [[0.3, 0.0], [0.7, 0.1]]}}


def short(**over: object) -> Scenario:
    src = load_scenario()._source.merged(SHORT)
    return Scenario.from_file(src.merged(over) if over else src)


def varied() -> list[Scenario]:
    """Runs that differ in plant, grade, steering and controller (all Ts = 1 ms)."""
    base = short()
    p = base.params
    return [
        base,
        short(controller={"kind": "smc"}),
        dataclasses.replace(base, inertia_scale=0.6),
        dataclasses.replace(base, params=p.replace(M=250.0, R_s=2.9, L_q=0.005, phi_f=0.066,
                                                   f_w=0.01, L_d=0.007)),
        short(grade={"points": [[0.2, 0.0], [0.5, -0.05], [0.8, 0.15]]}),
        short(steering={"points_deg": [[0.1, 0.0], [0.4, 3.0]]}),
        short(controller={"fuzzy_u_max": 5.0, "k_right": 15.0}),
        short(plant={"v_bus_limit": None}),
        short(controller={"accel_filter_tau": 0.004}),  # a batch of its own (a branch)
    ]


def assert_same(got: RunMetrics, want: RunMetrics) -> None:
    """Equal to the last bit, but for |V|: np.hypot may round its last bit unlike math.hypot
    (it only feeds that metric; a clamped voltage is scaled with math.hypot's)."""
    for f in dataclasses.fields(RunMetrics):
        a, b = getattr(got, f.name), getattr(want, f.name)
        if f.name == "peak_abs_v":
            assert a == pytest.approx(b, rel=1e-15), f.name
        else:
            assert a == b, f.name
    for v in got.as_dict().values():  # a table row: never NaN
        assert v is None or isinstance(v, (bool, int)) or math.isfinite(v)


def _batched(scns: list[Scenario]) -> list[RunMetrics | None]:
    """engine.simulate over each group of ``scns`` (however few lanes), in order."""
    out: list[RunMetrics | None] = [None] * len(scns)
    groups: dict[tuple[object, ...], list[int]] = {}
    for i, s in enumerate(scns):
        groups.setdefault(engine.group_key(s), []).append(i)
    for idx in groups.values():
        for i, m in zip(idx, engine.simulate([scns[i] for i in idx])):
            out[i] = m
    return out


def test_batch_equals_the_scalar_core_on_varied_runs():
    scns = varied()
    want = [run_one(s) for s in scns]
    for g, w in zip(_batched(scns), want):
        assert w.stable and w.steps == 1001
        assert g is not None
        assert_same(g, w)
    # the runs really differ (a batch that ignored a lane's settings would not)
    assert len({w.max_abs_e_m for w in want}) == len(want)
    assert run_batch(scns, workers=1) == want


def test_unstable_runs_are_finite_rows_with_their_verdict():
    # Ts = 5 ms: one lane's state leaves the drive's bounds (frozen in the batch), the other
    # lane's command is refused (handed back to the scalar loop); 3 ms: stable
    fast = [dataclasses.replace(short(ts=0.005), inertia_scale=0.5), short(ts=0.005),
            dataclasses.replace(short(ts=0.003), inertia_scale=0.5), short(ts=0.003)]
    # Ts 1 ms: the drive refuses the commands at 0.264 s, then stops the chair safe
    absurd = short(controller={"k_right": 400.0}, duration=0.6)
    scns = [*fast, absurd]
    want = [run_one(s) for s in scns]
    got = _batched(scns)
    assert got[1] is None and got[4] is None  # refused commands: handed back
    for i in (0, 2, 3):
        assert_same(got[i], want[i])  # type: ignore[arg-type]
    for g, w in zip(run_batch(scns, workers=1), want):
        assert_same(g, w)
    frozen, refused, ok, _, gain = want
    assert not frozen.stable and frozen.fault_t is None and frozen.unstable_t is not None
    assert frozen.steps == round(frozen.unstable_t / 0.005)  # the samples before it
    assert check_state(list(frozen.final_state), DriveParams()) is None  # kept: within bounds
    assert not refused.stable and refused.fault_t is not None
    assert ok.stable and ok.steps == 334
    assert not gain.stable and gain.fault_t is not None and gain.steps == 601


def test_worker_processes_give_the_same_rows():
    scns = [dataclasses.replace(short(ts=0.005, duration=0.5), inertia_scale=s)
            for s in (0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.4)]
    done: list[int] = []
    assert run_batch(scns, workers=2, on_done=done.append, max_chunk=2) == run_batch(
        scns, workers=1)
    assert sum(done) == len(scns) and len(done) >= 4  # progress as batches finish


def test_a_row_is_plain_values():
    row = run_one(short(ts=0.01, duration=0.1)).as_dict()
    assert {"max_abs_e_m", "peak_abs_v", "tv_vq", "stable", "unstable_t", "final_i_q_l"} <= set(row)
    assert all(v is None or type(v) in (float, int, bool) for v in row.values())


def test_the_paper_scenario_is_batchable_and_a_changed_field_is_not_unknown():
    assert runner.batchable(load_scenario())
    assert runner.batchable(short(ts=0.002))


# --- the vectorised twins, term by term -------------------------------------------------

def _lanes(n: int, seed: int) -> tuple[list[PlantModel], list[PiecewiseLinear]]:
    rnd = random.Random(seed)
    grades = [PiecewiseLinear(), PiecewiseLinear((1.0,), (0.05,)),
              PiecewiseLinear((0.5, 1.5), (0.0, 0.12)),
              PiecewiseLinear((0.2, 0.9, 2.0), (-0.1, 0.0, 0.2))]
    models, profiles = [], []
    for i in range(n):
        p = EPWParams().replace(**{k: getattr(EPWParams(), k) * rnd.uniform(0.8, 1.2)
                                   for k in ("M", "R_s", "L_d", "L_q", "phi_f", "f_w", "f_v",
                                             "J", "R")})
        g = grades[i % len(grades)]
        models.append(PlantModel(p, rnd.uniform(0.5, 1.5), g))
        profiles.append(g)
    return models, profiles


def test_pair_rates_are_bit_equal_to_the_model_lane_by_lane():
    rng = np.random.default_rng(4)
    models, profiles = _lanes(40, 2)
    grades = engine._Grades(profiles)
    batch = engine._Model(models, grades)
    for t in (0.0, 0.3, 0.75, 1.0, 1.7, 2.5):
        x = rng.uniform(-5, 5, (8, 40))
        v_d, v_q = rng.uniform(-150, 150, (2, 2, 40))
        grades.memo.clear()
        got = engine.pair_rates(t, x[2:], v_d, v_q, batch)
        for i, m in enumerate(models):
            xi = [x[r, i] for r in engine.PAIR_ROWS]  # model order from pair rows
            want = dynamics(t, xi, (v_d[0, i], v_d[1, i], v_q[0, i], v_q[1, i]), m)
            assert [got[engine.MODEL_ROWS[j], i] for j in range(8)] == want


def test_profiles_are_bit_equal_to_piecewise_linear():
    rnd = random.Random(7)
    profs = [PiecewiseLinear(), PiecewiseLinear((0.4,), (0.3,))]
    for n in (2, 3, 6):
        ts = sorted(rnd.uniform(0, 3) for _ in range(n))
        profs.append(PiecewiseLinear(tuple(ts), tuple(rnd.uniform(-1, 1) for _ in range(n))))
    batch = vector.Profiles(profs)
    times = [rnd.uniform(-1, 4) for _ in range(300)] + [t for p in profs for t in p.times]
    for t in times:
        assert batch(t).tolist() == [p(t) for p in profs]


def test_limit_voltage_equals_the_scalar_inverter_limit():
    rng = np.random.default_rng(9)
    v_d, v_q = rng.uniform(-250, 250, (2, 500))
    v_max = rng.choice([100.0, 150.0, np.inf], 500)
    d, q, mag, sat = vector.limit_voltage(v_d, v_q, v_max)
    for i in range(500):
        want = limit_voltage(v_d[i], v_q[i], None if np.isinf(v_max[i]) else v_max[i])
        assert (d[i], q[i], sat[i]) == (want[0], want[1], want[3])
        assert mag[i] == pytest.approx(want[2], rel=1e-15)


def test_state_and_command_faults_equal_the_drive_checks():
    rng = np.random.default_rng(11)
    n = 600
    x = rng.uniform(-1, 1, (8, n)) * np.array([[1e3], [1e3], [25], [25], [250], [250], [250],
                                                [250]])
    x[rng.integers(0, 8, 40), rng.integers(0, n, 40)] = np.nan
    x[rng.integers(0, 8, 20), rng.integers(0, n, 20)] = -np.inf
    x[:, :2] = 0.0
    x[2, 0], x[4, 1] = 20.0, -200.0  # exactly at the bounds: no fault
    dps = [DriveParams()] * n
    got = vector.state_faults(x, engine.state_bound(dps))
    for i in range(n):
        xi = [x[r, i] for r in engine.PAIR_ROWS]
        assert got[i] == (check_state(xi, dps[i]) is not None)
    assert not got[0] and not got[1]
    v = rng.uniform(-250, 250, (2, 2, n))
    v[0, 0, :10] = np.nan
    v[1, 1, 10:20] = np.inf
    mag = np.hypot(v[0], v[1])
    got = vector.command_faults(mag, 300.0)
    for i in range(n):
        want = any(check_command(v[0, w, i], v[1, w, i], dps[i], "").fault for w in (0, 1))
        assert got[i] == want


def test_fuzzy_tables_equal_the_maps_and_robust_the_scalar_law():
    rng = np.random.default_rng(13)
    kinds = [ControllerParams(kind="fsmc"), ControllerParams(kind="smc", smc_gain=2.0),
             ControllerParams(kind="fsmc", fuzzy_u_max=4.0, fuzzy_sigma_max=1.5)]
    n = 300
    cps = [kinds[i % 3] for i in range(n)]
    sigma = rng.uniform(-4, 4, n)
    sigma[:6] = (0.0, -0.0, 2.0, -2.0, 1.5, np.nan)
    sigma[6:12] = np.array([0.5, -1.0, 1.0, 0.001, -0.001, 1.999])  # nodes and near them
    per_kind = {id(cp): SlidingModeController(EPWParams(), cp, 0.001) for cp in kinds}
    ctls = [per_kind[id(cp)] for cp in cps]
    base = short()
    scns = [dataclasses.replace(base, controller=cp) for cp in cps]
    batch = engine._Controller(scns)
    got = batch.robust(sigma)
    want = [c.robust(s) for c, s in zip(ctls, sigma)]
    np.testing.assert_array_equal(got, want)
    fz = vector.FuzzyTables([c.fuzzy for c in ctls if c.fuzzy is not None])
    sf = sigma[[i for i, c in enumerate(ctls) if c.fuzzy is not None]]
    np.testing.assert_array_equal(fz(sf), [c.fuzzy(s) for c, s in
                                           zip([c for c in ctls if c.fuzzy], sf)])


def test_chunks_cover_every_run_once_within_their_caps(monkeypatch):
    scns = [*varied(), short(ts=0.005), short(ts=0.005), short(ts=0.005, duration=0.5)]
    monkeypatch.setattr(runner, "MAX_REF_BYTES", 1001 * 64)  # one reference a batch
    chunks = runner._chunks(scns, 2)
    assert sorted(i for c in chunks for i in c) == list(range(len(scns)))
    for c in chunks:
        assert len({engine.group_key(scns[i]) for i in c}) == 1
        assert len({engine.reference_key(scns[i]) for i in c}) == 1


def test_a_controller_model_apart_from_the_plant_is_batched_like_the_scalar_loop():
    base = short()
    scns = [short(controller={"model": {"M": 230.0, "R": 0.175, "L": 0.58}}),
            dataclasses.replace(base, params=base.params.replace(M=190.0, R=0.168)),
            short(controller={"model": {"phi_f": 0.055}}), base]
    assert all(runner.batchable(s) for s in scns)
    for g, s in zip(engine.simulate(scns), scns):
        assert g is not None
        assert_same(g, run_one(s))


def test_distinct_steerings_are_tabulated_together_like_the_scalar_generator():
    from epw_sim.batch import reference
    from epw_trajectory.differential import yaw_rate
    from epw_trajectory.steering import SteeringParams, SteeringShaper

    rng = np.random.default_rng(17)
    # the twins of the two math-calling formulas
    d, r = rng.uniform(-0.6, 0.6, 200), rng.uniform(-2, 2, 200)
    w, dw = reference.yaw_rates(2.1, -0.4, d, r, 0.87)
    for i in range(200):
        np.testing.assert_allclose((w[i], dw[i]), yaw_rate(2.1, -0.4, d[i], r[i], 0.87),
                                   rtol=1e-14, atol=1e-15)
    sh = SteeringShaper(SteeringParams(), 0.001)
    u0, cmd = rng.uniform(-0.7, 0.7, 200), rng.uniform(-1.0, 1.0, 200)
    got = reference.shaper_command(u0, cmd, sh.p.delta_max, sh.p.rate_max * sh.ts)
    for i in range(200):
        sh.u = u0[i]
        assert got[i] == sh.command(cmd[i])
    # the whole table, against one scalar generator per run (engine._references of one)
    scns = [short(steering={"points_deg": [[0.1 + 0.02 * i, 0.0], [0.5, -3.0 + i]]})
            for i in range(engine.VECTOR_REFS)]
    scns[1] = short(steering={"points_deg": [[0.1, 0.0], [0.3, 40.0]], "rate_max": 0.8,
                              "omega_n": 15.0})
    scns[2] = short(steering={"points_deg": []})
    vec, ix = engine._references(scns)
    assert ix is not None and list(ix) == list(range(len(scns)))
    want = np.concatenate([engine._references([s])[0] for s in scns], axis=2)
    np.testing.assert_allclose(vec, want, rtol=1e-12, atol=1e-12)
    # and the runs on them (np.tan rounds unlike math.tan now and then: last bits)
    for g, s in list(zip(engine.simulate(scns), scns))[:4]:  # the batch on the shared table
        w = run_one(s)
        assert g is not None and g.stable == w.stable and g.steps == w.steps
        assert g.max_abs_e_m == pytest.approx(w.max_abs_e_m, rel=1e-9, abs=1e-9)
        np.testing.assert_allclose(g.final_state, w.final_state, rtol=1e-9, atol=1e-9)
