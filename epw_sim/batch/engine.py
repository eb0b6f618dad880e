"""The scalar loop of :func:`epw_sim.offline.run` over N runs at once (numpy, one run a lane).

One source of the equations: the loop calls the project's own functions with arrays where the
scalar loop passes floats —

* plant: the parts of :func:`epw_plant.model.dynamics` (:func:`~epw_plant.pmsm.torque`,
  :func:`~epw_plant.pmsm.current_rates` on both motors at once, and
  :func:`~epw_plant.chassis.wheel_accelerations`) composed as it composes them
  (:func:`pair_rates`; ``tests/test_batch.py`` holds it bit-equal to ``dynamics``, and
  ``tests/test_model_parts.py`` ``dynamics`` to the fused ``stage_rates`` the scalar RK4
  runs), on constants that are arrays, made per run by ``PMSM.from_params`` /
  ``Chassis.from_params`` of a real :class:`~epw_plant.model.PlantModel`; RK4 with the
  integrator's sub-steps and stage times (the pose and the energy audit are not integrated:
  no metric reads them);
* controller: :meth:`epw_controller.smc.SlidingModeController.update` itself, on an instance
  whose constants are arrays (each lane's made by the real constructor) and whose robust term
  is vectorised (:class:`~epw_sim.batch.vector.FuzzyTables`, the maps' own tables);
* reference: the scalar :class:`~epw_trajectory.differential.ReferenceGenerator` run once per
  distinct reference (it does not depend on the plant), its samples tabulated; from
  ``VECTOR_REFS`` distinct steerings of one centre profile on, its vectorised form
  (:mod:`epw_sim.batch.reference`);
* drive: its normal path (the command is applied as it is), the inverter limit, the state
  self-check (:mod:`~epw_sim.batch.vector`'s twins).

A lane whose state fails the self-check ends there (its metrics are taken at that sample); a
lane whose command the drive refuses is handed back (``None``) for the scalar loop, whose
safe stop (short circuit, brake) the batch does not model. The arithmetic of every lane is
the scalar loop's, so the metrics agree to the last bits (``tests/test_batch.py``; the
exceptions: |V| by ``np.hypot``, and ``np.tan`` in a vectorised reference).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from types import SimpleNamespace
from typing import Any

import numpy as np

from epw_controller.fuzzy import FuzzyMap, FuzzyParams
from epw_controller.smc import FUZZY_KINDS, Measurement, SlidingModeController, fuzzy_u_max
from epw_plant.chassis import slope_sine, wheel_accelerations
from epw_plant.drive import DriveParams
from epw_plant.model import PlantModel
from epw_plant.pmsm import current_rates, torque
from epw_sim.batch import reference, vector
from epw_sim.batch.run_metrics import RunMetrics
from epw_sim.scenario import Scenario
from epw_trajectory.differential import reference_angles


@functools.lru_cache(maxsize=256)
def fuzzy_map(sigma_max: float, u_max: float) -> FuzzyMap:
    """The controller's fuzzy map (``SlidingModeController.retune`` builds the same), cached:
    a table costs about 7 ms to build."""
    return FuzzyMap(FuzzyParams(sigma_max=sigma_max, u_max=u_max))


def column(values: Sequence[Any]) -> Any:
    """One value per lane: a plain scalar when all lanes agree (cheaper, same bits), else an
    array."""
    v0 = values[0]
    if all(v == v0 for v in values):
        return v0
    if all(isinstance(v, (int, float)) for v in values):
        return np.array(values, dtype=float)
    return list(values)  # not arithmetic (e.g. the controller kind): read by no formula


def paired(c: Any) -> Any:
    """A column for (2, N) operands (both motors): an array tiled, since numpy broadcasts an
    (N,) operand over (2, N) about 1.6 times slower than it multiplies two (2, N) arrays."""
    return np.tile(c, (2, 1)) if isinstance(c, np.ndarray) else c


def stack(objs: Sequence[Any], pair: bool = False) -> Any:
    """Dataclass instances of one type as one instance whose fields are columns (``pair``:
    :func:`paired` columns)."""
    cls = type(objs[0])
    cols = (column([getattr(o, f.name) for o in objs]) for f in dataclasses.fields(cls))
    return cls(*(paired(c) if pair else c for c in cols))


def group_key(scn: Scenario) -> tuple[Any, ...]:
    """Runs with equal keys can share a batch: one sample grid, sub-steps and e'' filter (a
    branch of the control law)."""
    return (scn.ts, scn.n_steps, scn.substeps, scn.controller.accel_filter_tau)


class _Model:
    """What :func:`pair_rates` reads of a PlantModel (what ``dynamics`` reads), with columns
    for constants."""

    def __init__(self, models: Sequence[PlantModel], grade: Any) -> None:
        self.motor = stack([m.motor for m in models], pair=True)  # acts on both motors at once
        self.chassis = stack([m.chassis for m in models])
        self.w_per_speed = paired(column([m.w_per_speed for m in models]))
        self.grade = grade


class _Grades:
    """The lanes' grades at a time: one call of the scalar profile when all lanes share it,
    else :class:`~epw_sim.batch.vector.Profiles`; the stage times repeat, so values are kept
    for the current sample."""

    def __init__(self, profiles: Sequence[Any]) -> None:
        self.one = profiles[0] if all(p == profiles[0] for p in profiles) else None
        self.many = None if self.one is not None else vector.Profiles(profiles)
        self.memo: dict[float, Any] = {}

    def __call__(self, t: float) -> Any:
        v = self.memo.get(t)
        if v is None:
            v = self.one(t) if self.one is not None else self.many(t)  # type: ignore[misc]
            self.memo[t] = v
        return v


class _Controller(SlidingModeController):
    """N controllers as one: the constants of each lane's controller as columns; ``update``
    is the scalar class's own."""

    def __init__(self, scns: Sequence[Scenario]) -> None:
        ctls = []
        for s in scns:
            cc = s.controller_config
            # kind smc: the constructor's constants without a fuzzy table per lane (cached)
            ctls.append(SlidingModeController(
                cc.params, dataclasses.replace(cc.controller, kind="smc"), cc.ts))
        c0 = ctls[0]
        self.ts = c0.ts
        self.model = SimpleNamespace(**{f.name: column([getattr(c.model, f.name) for c in ctls])
                                        for f in dataclasses.fields(c0.model)})
        cps = [s.controller for s in scns]
        self.params = SimpleNamespace(**{f.name: column([getattr(p, f.name) for p in cps])
                                         for f in dataclasses.fields(cps[0])})
        self.fuzzy = None
        for name in ("_gain", "_a", "_b", "_c", "_pw"):
            setattr(self, name, column([getattr(c, name) for c in ctls]))
        self._prev = None
        self._e_acc = [0.0, 0.0]
        self._u_int = [0.0, 0.0]
        kinds = [p.kind for p in cps]
        self._fsmc = np.array([k in FUZZY_KINDS for k in kinds])
        self._fuzzy_all = bool(self._fsmc.all())
        self._tables = (vector.FuzzyTables([fuzzy_map(p.fuzzy_sigma_max, fuzzy_u_max(p))
                                            for p in cps]) if self._fsmc.any() else None)
        self._u = column([p.smc_gain for p in cps])
        self._ifsmc = np.array([k == "ifsmc" for k in kinds])
        self._ifsmc_all = bool(self._ifsmc.all())
        self._observer = None  # observer_bandwidth > 0 runs in the scalar loop
        self._id_gain = column([p.ifsmc_id_gain if k == "ifsmc" else 0.0
                                for p, k in zip(cps, kinds)])
        self._decoupling = column([p.ifsmc_decoupling if k == "ifsmc" else 1.0
                                   for p, k in zip(cps, kinds)])

    def robust(self, sigma: Any) -> Any:  # the scalar's branches, lane by lane
        smc = None if self._fuzzy_all else np.where(sigma > 0, -self._u, self._u)
        fz = None if self._tables is None else self._tables(sigma)
        if fz is None:
            return smc
        return fz if smc is None else np.where(self._fsmc, fz, smc)

    def integrates(self) -> bool:  # some lane is an ifsmc
        return bool(self._ifsmc.any())

    def integral(self, sigma: Any, v_d: Any, v_q: Any) -> Any:  # the scalar's, lane by lane
        cp = self.params
        u = self._u_int
        if self._ifsmc_all:
            out = (v_q[0] + u[0], v_q[1] + u[1])
        else:  # the other lanes' v_q as the scalar leaves it (no + 0.0)
            out = tuple(np.where(self._ifsmc, v_q[w] + u[w], v_q[w]) for w in (0, 1))
        self._u_int = [vector.integral_step(u[w], sigma[w], v_d[w], out[w], cp.integral_gain,
                                            self.ts, cp.integral_limit, cp.v_inverter)
                       for w in (0, 1)]
        return out


# Distinct references (of one centre profile) from which they are tabulated together
# (epw_sim.batch.reference) rather than one scalar generator each: that costs a seventh of a
# run_one per reference (CPU time measured side by side: 8 references cost the same both
# ways, 0.31 s for 1,001 samples; the vectorised cost barely grows with their number).
VECTOR_REFS = 12


def reference_key(s: Scenario) -> tuple[Any, ...]:
    """What the reference generator and the loop read of a scenario: runs with equal keys
    share one tabulated reference."""
    p = s.trajectory_config.params  # the generator's Table 1 (and offline.run's R for angles)
    return (s.trajectory, s.steering, s.steering_shaper, p.L, p.l, p.R, s.ts, s.n_steps)


def _references(scns: Sequence[Scenario]) -> tuple[np.ndarray, np.ndarray | None]:
    """The wheel references (rad) the scalar loop computes at each sample, per distinct
    reference: table ``(n + 1, 8, U)`` of ref0's positions, speeds, accelerations (right,
    left) and ref1's accelerations; and the lane -> column index (None: one column)."""
    keys: dict[tuple[Any, ...], int] = {}
    idx = []
    firsts: list[Any] = []
    for s in scns:  # what ReferenceGenerator and the loop read of a scenario
        key = reference_key(s)
        if key not in keys:
            keys[key] = len(firsts)
            firsts.append(s)
        idx.append(keys[key])
    n = firsts[0].n_steps
    tab = np.empty((n + 1, 8, len(firsts)))
    shared: dict[tuple[Any, ...], list[int]] = {}  # one centre profile and wheel radius
    for u, s in enumerate(firsts):
        shared.setdefault((s.trajectory, s.trajectory_config.params.R), []).append(u)
    scalar = []
    for cols in shared.values():
        if len(cols) >= VECTOR_REFS:
            tab[:, :, cols] = reference.tabulate([firsts[u] for u in cols])
        else:
            scalar += cols
    for u in scalar:
        s = firsts[u]
        tc = s.trajectory_config
        gen = tc.build()
        R = tc.params.R  # offline.run's: the reference generator's wheel radius
        ts = s.ts
        col = tab[:, :, u]
        for k in range(n + 1):  # as offline.run: the command at out.t = k ts
            r0, r1 = gen.step(s.steering(k * ts))
            (p0, v0, a0) = reference_angles(r0, R)
            a1 = reference_angles(r1, R)[2]
            col[k] = (p0[0], p0[1], v0[0], v0[1], a0[0], a0[1], a1[0], a1[1])
    return tab, (None if len(firsts) == 1 else np.array(idx))


# The lanes' state in wheel pairs, so one call of a motor's function serves both motors:
# rows S_r, S_l | v_r, v_l | i_d_r, i_d_l | i_q_r, i_q_l (the model's order is
# S_r, S_r', S_l, S_l', i_d_r, i_d_l, i_q_r, i_q_l; MODEL_ROWS maps one to the other).
PAIR_ROWS = (0, 2, 1, 3, 4, 5, 6, 7)  # pair row i holds model state PAIR_ROWS[i]
MODEL_ROWS = (0, 2, 1, 3, 4, 5, 6, 7)  # model state j sits in pair row MODEL_ROWS[j]


def state_bound(dps: Sequence[DriveParams]) -> np.ndarray:
    """The self-check's bounds (pair rows x lanes) for :func:`vector.state_faults`: the
    positions need only be finite, the speeds and currents within the drive's maxima."""
    bound = np.empty((8, len(dps)))
    bound[0:2] = np.finfo(float).max
    bound[2:4] = column([d.speed_max for d in dps])
    bound[4:8] = column([d.current_max for d in dps])
    return bound


def pair_rates(t: float, z: np.ndarray, v_d: np.ndarray, v_q: np.ndarray, m: Any
               ) -> np.ndarray:
    """:func:`epw_plant.model.dynamics` of N lanes, composed of the same parts: ``z`` = the
    pair rows 2..7 (speeds, i_d, i_q) at a stage, ``v_d``, ``v_q`` (2, N) the applied
    voltages; returns the 8 derivatives in pair rows (``tests/test_batch.py``: bit-equal to
    ``dynamics`` lane by lane)."""
    v, i_d, i_q = z[0:2], z[2:4], z[4:6]
    cem = torque(m.motor, i_d, i_q)
    a_r, a_l = wheel_accelerations(m.chassis, cem[0], cem[1], v[0], v[1],
                                   slope_sine(m.grade(t)))
    did, diq = current_rates(m.motor, i_d, i_q, m.w_per_speed * v, v_d, v_q)
    return np.concatenate((v, a_r[None], a_l[None], did, diq))


def _as_output(x: np.ndarray, r_plant: float, r_loop: float) -> tuple[float, ...]:
    """A lane's 8 states in model order as run_one reads them from the plant's output:
    positions and speeds through the wheel angle (x / R * R), the currents as they are."""
    out = [float(x[r]) for r in MODEL_ROWS]
    for j in range(4):
        out[j] = out[j] / r_plant * r_loop
    return tuple(out)


def _lane(c: Any, i: int) -> float:
    return float(c[i]) if isinstance(c, np.ndarray) else float(c)


def simulate(scns: Sequence[Scenario]) -> list[RunMetrics | None]:
    """The metrics of runs that share :func:`group_key`, in order; None for a run the drive
    would stop safe (to be run by the scalar loop)."""
    s0 = scns[0]
    if any(group_key(s) != group_key(s0) for s in scns):
        raise ValueError("simulate: the runs of one batch must share ts, n_steps, substeps "
                         "and accel_filter_tau")
    N = len(scns)
    ts, n, sub = s0.ts, s0.n_steps, s0.substeps
    plants = [s.plant_config for s in scns]
    grades = _Grades([pc.grade for pc in plants])
    model = _Model([PlantModel(pc.params, pc.inertia_scale, pc.grade) for pc in plants], grades)
    ctl = _Controller(scns)
    ref_tab, ref_ix = _references(scns)
    dps = [DriveParams(v_limit=s.v_bus_limit) for s in scns]  # offline.run's supervisor
    v_lim = column([np.inf if s.v_bus_limit is None else s.v_bus_limit for s in scns])
    v_fault = column([d.v_fault for d in dps])
    bound = state_bound(dps)
    R_p = column([pc.params.R for pc in plants])  # the plant's: its wheel angles
    R = column([s.params.R for s in scns])  # the loop's: reference angles, metrics

    y = np.zeros((8, N))  # pair rows
    h = ts / sub
    h2 = 0.5 * h
    h6 = h / 6.0
    alive = np.ones(N, dtype=bool)
    max_e = np.zeros((2, N))
    sum_e2 = np.zeros((2, N))
    tv = np.zeros((2, N))
    peak_v = np.zeros((2, N))
    last_vq: Any = None
    ref_m = np.empty((2, N))
    out: list[RunMetrics | None] = [None] * N
    y_prev = y

    def finish(lanes: np.ndarray, steps: int, state: np.ndarray, unstable_t: float | None
               ) -> None:
        dur = (steps - 1) * ts if steps > 1 else 0.0  # MetricsAccumulator.duration
        for i in np.flatnonzero(lanes):
            e = (float(max_e[0, i]), float(max_e[1, i]))
            rms = [float(np.sqrt(sum_e2[w, i] / max(steps, 1))) for w in (0, 1)]
            tvs = [float(tv[w, i]) / dur if dur > 0 else 0.0 for w in (0, 1)]
            out[i] = RunMetrics(
                max_abs_e_right_m=e[0], max_abs_e_left_m=e[1], max_abs_e_m=max(e),
                rms_e_m=max(rms), peak_abs_v=float(max(peak_v[0, i], peak_v[1, i])),
                tv_vq=max(tvs), stable=unstable_t is None, unstable_t=unstable_t,
                fault_t=None, steps=steps,
                final_state=_as_output(state[:, i], _lane(R_p, i), _lane(R, i)))

    with np.errstate(all="ignore"):  # lanes that ended carry on as garbage, unread
        for k in range(n + 1):
            if k > 0:
                bad = vector.state_faults(y, bound) & alive
                if bad.any():
                    finish(bad, k, y_prev, k * ts)
                    alive &= ~bad
                    y[:, bad] = 0.0
                    if not alive.any():
                        break
            # the plant's output and the controller (offline.run's sample k)
            alpha = y[0:2] / R_p
            omega = y[2:4] / R_p
            r = ref_tab[k] if ref_ix is None else ref_tab[k][:, ref_ix]
            if ref_ix is None:
                r = r[:, 0].tolist()
            cmd = ctl.update(Measurement((alpha[0], alpha[1]), (omega[0], omega[1]),
                                         (y[4], y[5]), (y[6], y[7])),
                             ((r[0], r[1]), (r[2], r[3]), (r[4], r[5])),
                             (None, None, (r[6], r[7])))  # ref1: only its accelerations
            v_d = np.array(cmd.v_d)
            v_q = np.array(cmd.v_q)
            mag = np.hypot(v_d, v_q)
            refused = vector.command_faults(mag, v_fault) & alive
            if refused.any():
                alive &= ~refused
                if not alive.any():
                    break
            if not (mag <= v_lim).all():  # the inverter limit (integrator.limit_voltage)
                v_d[0], v_q[0], mag[0], _ = vector.limit_voltage(v_d[0], v_q[0], v_lim)
                v_d[1], v_q[1], mag[1], _ = vector.limit_voltage(v_d[1], v_q[1], v_lim)
            # metrics (MetricsAccumulator.add as epw-simulate feeds it)
            ref_m[0] = r[0] * R
            ref_m[1] = r[1] * R
            e = np.abs(alpha * R - ref_m)
            np.maximum(max_e, e, out=max_e)
            sum_e2 += e * e
            np.maximum(peak_v, mag, out=peak_v)
            if last_vq is not None:
                tv += np.abs(v_q - last_vq)
            last_vq = v_q
            if k == n:
                break
            # RK4 over [t_k, t_k+1] under the held voltages (integrator.rk4, PlantStepper.step)
            grades.memo.clear()
            t0 = k * ts
            y_prev = y
            for j in range(sub):
                t = t0 + j * h
                z = y[2:]
                k1 = pair_rates(t, z, v_d, v_q, model)
                k2 = pair_rates(t + h2, z + h2 * k1[2:], v_d, v_q, model)
                k3 = pair_rates(t + h2, z + h2 * k2[2:], v_d, v_q, model)
                k4 = pair_rates(t + h, z + h * k3[2:], v_d, v_q, model)
                y = y + h6 * (k1 + 2.0 * (k2 + k3) + k4)
    finish(alive, n + 1, y, None)
    return out
