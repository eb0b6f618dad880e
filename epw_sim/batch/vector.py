"""Vectorised twins of the few scalar functions of the loop that do not broadcast over runs.

Each takes arrays with one entry per run (shape ``(N,)``) where its scalar twin takes floats,
and computes the same floating-point operations in the same order, so it gives the same bits
(``tests/test_batch.py`` holds every one of them equal to its twin on random inputs):

* :func:`profile_at` — :class:`epw_core.signals.PiecewiseLinear` of N runs at one time;
* :func:`limit_voltage` — :func:`epw_plant.integrator.limit_voltage` (an unclamped |V| by
  ``np.hypot``, which may differ from ``math.hypot`` in the last bit; a clamped one, which
  scales the voltages, by ``math.hypot``);
* :func:`state_faults` — :func:`epw_plant.drive.check_state` (True where it finds a fault);
* :func:`command_faults` — the fault half of :func:`epw_plant.drive.check_command`;
* :class:`FuzzyTables` — :meth:`epw_controller.fuzzy.FuzzyMap.__call__` on the maps' own tables;
* :func:`integral_step` — :func:`epw_controller.integral.integral_step` (ifsmc's integral).

The physics (motor, chassis, control law) needs no twin: those functions are plain arithmetic
and take the arrays as they are (see :mod:`epw_sim.batch.engine`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from epw_controller.fuzzy import FuzzyMap
from epw_core.signals import PiecewiseLinear

Array = NDArray[np.float64]


class Profiles:
    """N piecewise-linear profiles evaluated together: ``profiles(t)`` = ``[p(t) for p in ps]``.

    Points are padded to a common count by repeating each profile's last point (never
    reached: the index stops at the profile's own last point).
    """

    def __init__(self, profiles: Sequence[PiecewiseLinear]) -> None:
        n = max(2, max(len(p.times) for p in profiles))  # >= 2: i and i - 1 exist
        self.count = np.array([len(p.times) for p in profiles])
        t = np.full((len(profiles), n), np.inf)
        y = np.zeros((len(profiles), n))
        for i, p in enumerate(profiles):
            if p.times:
                k = len(p.times)
                t[i, :k] = p.times
                y[i, :k] = p.values
                y[i, k:] = p.values[-1]
        self.t = t
        self.y = y
        rows = np.arange(len(profiles))
        self.rows = rows
        last = np.maximum(self.count - 1, 0)
        self.first_t, self.first_y = t[:, 0], y[:, 0]
        self.last_t, self.last_y = t[rows, last], y[rows, last]
        self.empty = self.count == 0

    def __call__(self, t: float) -> Array:
        return profile_at(self, t)


def profile_at(p: Profiles, t: float) -> Array:
    """Every profile of ``p`` at time ``t`` (s), as ``PiecewiseLinear.__call__`` computes it."""
    i = np.count_nonzero(p.t <= t, axis=1)  # bisect.bisect_right(times, t)
    i = np.clip(i, 1, np.maximum(p.count - 1, 1))
    rows = p.rows
    t0, t1 = p.t[rows, i - 1], p.t[rows, i]
    y0, y1 = p.y[rows, i - 1], p.y[rows, i]
    with np.errstate(all="ignore"):  # the branches below replace the lanes a formula misses
        mid = y0 + (y1 - y0) * (t - t0) / (t1 - t0)
    out = np.where(t >= p.last_t, p.last_y, mid)
    out = np.where(t <= p.first_t, p.first_y, out)
    return np.where(p.empty, 0.0, out)


def limit_voltage(v_d: Array, v_q: Array, v_max: Array | float
                  ) -> tuple[Array, Array, Array, NDArray[np.bool_]]:
    """The inverter limit of N motors: ``(v_d, v_q, |V|, saturated)``; ``v_max`` inf = off."""
    mag = np.hypot(v_d, v_q)
    sat = ~(mag <= v_max)  # a NaN magnitude is scaled, as the scalar's `else` does
    if sat.any():  # the clamped lanes' scale from math.hypot, the scalar's (last bits)
        mag = mag.copy()
        for i in np.flatnonzero(sat):
            mag[i] = math.hypot(v_d[i], v_q[i])
    with np.errstate(all="ignore"):
        k = v_max / mag
    return (np.where(sat, v_d * k, v_d), np.where(sat, v_q * k, v_q),
            np.where(sat, v_max, mag), sat)


def state_faults(x: Array, bound: Array) -> NDArray[np.bool_]:
    """Per lane (columns of ``x``): ``check_state`` finds a fault — some entry not finite or
    beyond its bound (``bound`` = the float maximum for an entry that need only be finite)."""
    with np.errstate(invalid="ignore"):
        return np.asarray(~(np.abs(x) <= bound).all(axis=0))  # NaN fails <=, so does inf


def command_faults(mag: Array, v_fault: Array | float) -> NDArray[np.bool_]:
    """Per lane (columns of the motors' |v_dq| ``mag``, from ``np.hypot``): ``check_command``
    finds a fault in some motor's command — not finite (then |V| is NaN or inf) or |V| beyond
    ``v_fault``."""
    with np.errstate(invalid="ignore"):
        return np.asarray(~(mag <= v_fault).all(axis=0))


class FuzzyTables:
    """The fuzzy maps of N runs (one ``FuzzyMap`` per run, shared where equal), evaluated as
    ``FuzzyMap.__call__`` does: the same table entries, the same interpolation formula."""

    def __init__(self, maps: Sequence[FuzzyMap]) -> None:
        uniq: dict[int, int] = {}
        tables: list[FuzzyMap] = []
        idx = []
        for m in maps:
            if id(m) not in uniq:
                uniq[id(m)] = len(tables)
                tables.append(m)
            idx.append(uniq[id(m)])
        n = {len(m._y) for m in tables}
        if len(n) != 1:
            raise ValueError("fuzzy maps of one batch must have one table size")
        self.single = len(tables) == 1
        ys = np.array([m._y for m in tables])
        ds = np.array([m._d + [0.0] for m in tables])  # padded: index nm1 is never read
        ix = np.array(idx)
        if self.single:
            self.y, self.d = ys[0], ds[0]
        else:
            self.y, self.d, self.ix = ys, ds, ix
        self.inv_h = np.array([tables[i]._inv_h for i in idx])
        self.nm1 = tables[0]._nm1
        self.sat = np.array([tables[i].saturation for i in idx])

    def __call__(self, sigma: Array) -> Array:
        """U_c (V) of every run at its sliding surface ``sigma`` (m/s²)."""
        neg = sigma < 0.0
        t = np.abs(sigma) * self.inv_h  # = -sigma * inv_h where sigma < 0, exactly
        inside = t < self.nm1
        i = np.where(inside, t, 0.0).astype(np.intp)
        if self.single:
            val = self.y[i] + self.d[i] * (t - i)
        else:
            val = self.y[self.ix, i] + self.d[self.ix, i] * (t - i)
        pos = np.where(inside, val, np.where(t >= self.nm1, -self.sat, np.nan))
        return np.where(neg, np.where(inside, -val, self.sat), pos)


def integral_step(u: Array, sigma: Array, v_d: Array, v_q: Array, k_i: Array | float,
                  ts: float, limit: Array | float, v_max: Array | float) -> Array:
    """ifsmc's integral voltage (V) of the next sample for N lanes, as the scalar twin: held
    where the command is beyond ``v_max`` and the increment would deepen it, else stepped
    and clipped to ±``limit`` (np.clip of a float is min(max(...)): the same bits)."""
    hold = (sigma * v_q < 0.0) & (v_d * v_d + v_q * v_q > v_max * v_max)
    stepped = np.clip(u - k_i * ts * sigma, -limit, limit)
    return np.where(hold, u, stepped)
