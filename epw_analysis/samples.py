"""The per-sample reductions of one streaming pass: metrics, plotted series, energy.

:class:`SamplePass` takes the joined samples in stamp order (:meth:`SamplePass.emit`), feeds
each to the offline simulation's own :class:`~epw_sim.metrics.MetricsAccumulator` (exact over
every sample) and, block by block in numpy, to the envelopes, the path, the slope and steering
intervals and the :class:`~epw_analysis.energy.EnergyBalance`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from epw_analysis.energy import EnergyBalance
from epw_analysis.result import RunAnalysis
from epw_analysis.series import Decimated, Envelope, Intervals
from epw_analysis.topics import (
    CEM_L,
    CEM_R,
    DELTA,
    DRATE,
    GRADE_C,
    ID_L,
    ID_R,
    IQ_L,
    IQ_R,
    OX,
    OY,
    OYAW,
    POS_L,
    POS_R,
    RA_L,
    RA_R,
    RP_L,
    RP_R,
    RV_L,
    RV_R,
    SERIES,
    STEER_IN,
    VD_L,
    VD_R,
    VEL_L,
    VEL_R,
    VM_L,
    VM_R,
    VQ_L,
    VQ_R,
)
from epw_msgs_py import contract as c
from epw_plant.params import EPWParams
from epw_sim.metrics import MetricsAccumulator


class SamplePass:
    """State of one streaming pass over a bag, after the join (times from header stamps,
    ns)."""

    BLOCK = 4096
    """Samples per numpy block."""

    def __init__(self, run: RunAnalysis, params: EPWParams, buckets: int) -> None:
        self.run = run
        self.R = run.wheel_radius_m
        self.acc: MetricsAccumulator | None = None
        self.first: tuple[Any, ...] | None = None
        self.last_stamp = -1
        self.stamps: list[int] = []
        self.rows: list[list[float]] = []
        self.prev_row: np.ndarray | None = None
        self.prev_t: float | None = None
        self.env = Envelope(len(SERIES), buckets)
        self.path = Decimated(4)
        self.ref_path = Decimated(4)
        self.track = params.L
        self._ref_pose: tuple[float, float, float, float, float, float] | None = None
        self.slope = Intervals()
        self.slope_change = Intervals()
        self.steer = Intervals()
        self.steer_change = Intervals()
        self.first_row: np.ndarray | None = None
        self.energy = EnergyBalance(params, run.wheel_radius_m)
        self.ts_ns: int | None = None

    # -- per sample
    def emit(self, stamp: int, row: list[float]) -> None:
        """Take the sample of header stamp ``stamp`` (ns); ``row`` has the columns of
        :mod:`.topics` (angles and rates of the wheels, not yet times R)."""
        if stamp <= self.last_stamp:
            self.run.out_of_order_samples += 1
            return
        if self.ts_ns is None and self.last_stamp >= 0:
            self.ts_ns = stamp - self.last_stamp
            for iv in (self.slope, self.slope_change, self.steer, self.steer_change):
                iv.gap = 2.5e-9 * self.ts_ns  # bridge a sample or two
        self.last_stamp = stamp
        R = self.R
        args = (
            stamp * 1e-9,
            (row[POS_R] * R, row[POS_L] * R), (row[RP_R] * R, row[RP_L] * R),
            (row[VEL_R] * R, row[VEL_L] * R), (row[RV_R] * R, row[RV_L] * R),
            (row[VQ_R], row[VQ_L]), (row[VM_R], row[VM_L]),
            (row[ID_R], row[ID_L]), (row[IQ_R], row[IQ_L]), (row[CEM_R], row[CEM_L]),
        )
        acc = self.acc
        if acc is None:
            if self.first is None:
                self.first = args
            else:
                self._make_acc()
                self.acc.add(*args)  # type: ignore[union-attr]
        else:
            acc.add(*args)
        self.stamps.append(stamp)
        self.rows.append(row)
        if len(self.rows) >= self.BLOCK:
            self.flush_block()

    def _make_acc(self) -> None:
        ts_ns = self.ts_ns or 1_000_000
        self.acc = MetricsAccumulator(window=max(1, round(5_000_000 / ts_ns)))
        if self.first is not None:
            self.acc.add(*self.first)
            self.first = None

    def finish(self) -> None:
        """End of the stream: the last block (and the accumulator of a one-sample run)."""
        if self.acc is None and self.first is not None:
            self._make_acc()
        self.flush_block()

    def _feed_reference_path(self, t: np.ndarray, vr: np.ndarray) -> None:
        """The pose the reference rim speeds ``vr`` (m/s, right and left) drive, from the
        origin (as ``epw_plant.scene.ReferencePose``, forward Euler per sample)."""
        v = 0.5 * (vr[:, 0] + vr[:, 1])
        w = (vr[:, 0] - vr[:, 1]) / self.track
        t0, x0, y0, yaw0, v0, w0 = self._ref_pose or (float(t[0]), 0.0, 0.0, 0.0, 0.0, 0.0)
        dt = np.diff(t, prepend=t0)
        v_prev = np.r_[v0, v[:-1]]  # each step at the previous sample's speeds
        w_prev = np.r_[w0, w[:-1]]
        yaw = yaw0 + np.cumsum(w_prev * dt)
        heading = yaw - w_prev * dt  # (the heading during the step)
        x = x0 + np.cumsum(v_prev * np.cos(heading) * dt)
        y = y0 + np.cumsum(v_prev * np.sin(heading) * dt)
        self.ref_path.feed(np.column_stack((t, x, y, yaw)))
        self._ref_pose = (float(t[-1]), float(x[-1]), float(y[-1]), float(yaw[-1]),
                          float(v[-1]), float(w[-1]))

    # -- per block (numpy)
    def flush_block(self) -> None:
        """Reduce the samples taken since the last block."""
        if not self.rows:
            return
        a = np.array(self.rows, dtype=float)
        t = np.array(self.stamps, dtype=np.int64) * 1e-9
        self.rows, self.stamps = [], []
        if self.first_row is None:
            self.first_row = a[0].copy()
        R = self.R
        S = a[:, [POS_R, POS_L]] * R
        Sr = a[:, [RP_R, RP_L]] * R
        v = a[:, [VEL_R, VEL_L]] * R
        vr = a[:, [RV_R, RV_L]] * R
        has = self.run.has
        delta = a[:, DELTA] if c.STEERING_STATE in has else a[:, STEER_IN]
        cols = np.column_stack((
            S, Sr, v, vr, a[:, [RA_R, RA_L]] * R,
            (S - Sr) * 1e3, (v - vr) * 1e3,
            a[:, [CEM_R, CEM_L]], a[:, [IQ_R, IQ_L]], a[:, [ID_R, ID_L]],
            a[:, [VD_R, VD_L]], a[:, [VQ_R, VQ_L]], a[:, [VM_R, VM_L]],
            (Sr[:, 1] - Sr[:, 0]) * 1e3, a[:, GRADE_C] * 100.0, np.degrees(delta),
        ))
        self.env.feed(t, cols)
        if c.ODOM in has:
            self.path.feed(np.column_stack((t, a[:, OX], a[:, OY], a[:, OYAW])))
        self._feed_reference_path(t, vr)
        g = a[:, GRADE_C]
        self.slope.feed(t, np.abs(g) > 1e-12)
        self.steer.feed(t, np.abs(delta) > 1e-12)
        # changes: compare with the previous sample (carried across blocks)
        prev = self.prev_row
        g_prev = np.r_[prev[GRADE_C] if prev is not None else g[0], g[:-1]]
        d_prev_val = (prev[DELTA] if c.STEERING_STATE in has else prev[STEER_IN]) \
            if prev is not None else delta[0]
        d_prev = np.r_[d_prev_val, delta[:-1]]
        self.slope_change.feed(t, np.abs(g - g_prev) > 1e-12)
        moving = np.abs(delta - d_prev) > 1e-12
        if c.STEERING_STATE in has:
            moving |= np.abs(a[:, DRATE]) > 1e-6
        self.steer_change.feed(t, moving)
        # energy over intervals, including the one joining the previous block
        if prev is not None:
            a2 = np.vstack((prev, a))
            t2 = np.r_[self.prev_t, t]
        else:
            a2, t2 = a, t
        if len(a2) >= 2:
            dt = np.diff(t2)
            if self.ts_ns:
                self.run.gaps += int(np.count_nonzero(dt > 1.5e-9 * self.ts_ns))
            self.energy.feed(a2, dt)
        self.prev_row = a[-1].copy()
        self.prev_t = float(t[-1])

