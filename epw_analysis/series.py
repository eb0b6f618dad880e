"""Bounded-memory reductions of a streamed run, for the figures.

:class:`Envelope` keeps min/max of several series per time bucket (the bucket width doubles
as the run grows), :class:`Decimated` a polyline at a doubling stride, :class:`Intervals`
the (start, end) times where a condition holds.  Times in s.
"""

from __future__ import annotations

import math

import numpy as np


class Envelope:
    """Min/max of ``k`` series per time bucket, at most ``capacity`` buckets.

    Buckets are ``width`` s wide from ``t0``; when a time falls past the last bucket the
    buckets are merged pairwise and the width doubles.  ``points(i)`` gives a polyline that
    draws like the full-resolution series at the figure's pixel resolution.
    """

    def __init__(self, k: int, capacity: int = 2048) -> None:
        self.k = k
        self.capacity = max(16, int(capacity))
        self.t0: float | None = None
        self.width = 0.0
        self.lo = np.full((self.capacity, k), np.nan)
        self.hi = np.full((self.capacity, k), np.nan)
        self.used = 0

    def _coarsen(self) -> None:
        n = self.capacity // 2
        lo = self.lo.reshape(n, 2, self.k)
        hi = self.hi.reshape(n, 2, self.k)
        new_lo = np.full_like(self.lo, np.nan)
        new_hi = np.full_like(self.hi, np.nan)
        new_lo[:n] = np.fmin(lo[:, 0], lo[:, 1])
        new_hi[:n] = np.fmax(hi[:, 0], hi[:, 1])
        self.lo, self.hi = new_lo, new_hi
        self.width *= 2.0
        self.used = (self.used + 1) // 2

    def feed(self, t: np.ndarray, values: np.ndarray) -> None:
        """Add samples at sorted times ``t`` (s); ``values`` has shape (len(t), k)."""
        if len(t) == 0:
            return
        if self.t0 is None:
            self.t0 = float(t[0])
            span = float(t[-1]) - self.t0
            self.width = max(span / (self.capacity / 2), 1e-9)
        while float(t[-1]) - self.t0 >= self.width * self.capacity:
            self._coarsen()
        idx = ((t - self.t0) / self.width).astype(np.int64)
        np.clip(idx, 0, self.capacity - 1, out=idx)
        starts = np.flatnonzero(np.r_[True, idx[1:] != idx[:-1]])
        ids = idx[starts]
        with np.errstate(invalid="ignore"):
            blo = np.fmin.reduceat(values, starts, axis=0)
            bhi = np.fmax.reduceat(values, starts, axis=0)
        self.lo[ids] = np.fmin(self.lo[ids], blo)
        self.hi[ids] = np.fmax(self.hi[ids], bhi)
        self.used = max(self.used, int(ids[-1]) + 1)

    def points(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """``(t, y)`` polyline of series ``i``: each bucket's min then max at its centre."""
        if self.t0 is None:
            return np.empty(0), np.empty(0)
        lo = self.lo[: self.used, i]
        hi = self.hi[: self.used, i]
        ok = ~np.isnan(lo)
        tc = self.t0 + (np.arange(self.used)[ok] + 0.5) * self.width
        return np.repeat(tc, 2), np.column_stack((lo[ok], hi[ok])).ravel()

    def extent(self, i: int) -> tuple[float, float]:
        """(min, max) of series ``i`` over everything fed (NaN if nothing)."""
        lo = self.lo[: self.used, i]
        hi = self.hi[: self.used, i]
        if not np.any(~np.isnan(lo)):
            return math.nan, math.nan
        return float(np.nanmin(lo)), float(np.nanmax(hi))


class Decimated:
    """A polyline kept at a doubling stride so that at most ``capacity`` points remain."""

    def __init__(self, k: int, capacity: int = 4096) -> None:
        self.k = k
        self.capacity = capacity
        self.stride = 1
        self.count = 0
        self.kept: list[np.ndarray] = []
        self.n_kept = 0
        self.last: np.ndarray | None = None

    def feed(self, values: np.ndarray) -> None:
        """Append rows of shape (n, k)."""
        n = len(values)
        if n == 0:
            return
        first = (-self.count) % self.stride
        sel = values[first::self.stride]
        self.kept.append(sel)
        self.n_kept += len(sel)
        self.count += n
        self.last = values[-1]
        while self.n_kept > self.capacity:
            allv = np.concatenate(self.kept)[::2]
            self.kept = [allv]
            self.n_kept = len(allv)
            self.stride *= 2

    def array(self) -> np.ndarray:
        """The kept rows, with the very last row appended if it was not kept."""
        if not self.kept:
            return np.empty((0, self.k))
        arr = np.concatenate(self.kept)
        if self.last is not None and not np.array_equal(arr[-1], self.last):
            arr = np.vstack((arr, self.last))
        return arr


class Intervals:
    """Time intervals where a boolean condition holds, streamed; gaps up to ``gap`` s are
    bridged and at most ``limit`` intervals are kept (later ones are merged into the last)."""

    def __init__(self, gap: float = 0.0, limit: int = 200) -> None:
        self.gap = gap
        self.limit = limit
        self.closed: list[tuple[float, float]] = []
        self.start: float | None = None
        self.end: float | None = None

    def feed(self, t: np.ndarray, mask: np.ndarray) -> None:
        """Add samples at sorted times ``t`` (s) where the condition is ``mask``."""
        if not len(t):
            return
        on = np.flatnonzero(mask)
        if not len(on):
            return
        # runs of consecutive True indices
        breaks = np.flatnonzero(np.diff(on) > 1)
        run_starts = np.r_[on[0], on[breaks + 1]]
        run_ends = np.r_[on[breaks], on[-1]]
        for a, b in zip(t[run_starts], t[run_ends]):
            self._add(float(a), float(b))

    def _add(self, a: float, b: float) -> None:
        if self.end is not None and a - self.end <= self.gap:
            self.end = max(self.end, b)
            return
        if self.start is not None:
            if len(self.closed) >= self.limit:
                self.end = max(self.end or b, b)
                return
            self.closed.append((self.start, self.end if self.end is not None else self.start))
        self.start, self.end = a, b

    def result(self) -> list[tuple[float, float]]:
        """The intervals found, (start, end) in s."""
        out = list(self.closed)
        if self.start is not None:
            out.append((self.start, self.end if self.end is not None else self.start))
        return out

