"""Fuzzy robust term U_c(sigma) of the fuzzy sliding-mode controller (paper Table 2).

Input: sliding surface ``sigma`` [m/s^2]. Output: robust voltage term ``U_c`` [V], added to the
q-axis voltage command. Pure Python/numpy; no ROS dependency.

Rule base (Table 2, output labels read as signed values)::

    NB -> VB,  NS -> B,  Z -> M,  PS -> S,  PB -> VS

VB is the largest positive correction (sigma most negative), VS the largest negative one.

Membership functions, in normalised units ``x = sigma / sigma_max`` and ``y = U_c / u_max``:

* input, universe x in [-1, 1]: triangles NB, NS, Z, PS, PB centred at -1, -0.5, 0, 0.5, 1,
  feet at +-0.5 from the centre. NB/PB are shoulders (membership 1 beyond the universe); the
  input is clipped to the universe, so the output saturates for ``|sigma| >= sigma_max``.
  At any x exactly two adjacent sets fire and their degrees sum to 1.
* output, universe y in [-1, 1]: triangles VB, B, M, S, VS centred at +1, +0.5, 0, -0.5, -1,
  feet at +-0.5 from the centre; VB and VS are cut at the universe bounds (half-triangles).

Inference is Mamdani: min implication, max aggregation, centroid defuzzification. Consequences
(closed forms, in physical units):

* The output never reaches +-u_max: at saturation only PB (or NB) fires, the aggregate is the
  VS (VB) half-triangle and its centroid is at 5/6 of the bound, so
  ``saturation = U_c(-sigma_max) = 5/6 * u_max`` (``FuzzyMap.saturation``).
* Small-signal slope: ``dU_c/dsigma (0) = -1.5 * u_max / sigma_max`` (``FuzzyMap.gain_at_zero``),
  i.e. 1.8 times steeper than the secant to saturation (``-5/6 * u_max / sigma_max``).
* The map is odd (U_c(-sigma) = -U_c(sigma), U_c(0) = 0) and non-increasing.

Implementation. The aggregated output set is piecewise linear in y; its kinks lie in the
candidate set {output vertices 0, +-0.5, +-1; adjacent-triangle crossings +-0.25, +-0.75; points
``c_k +- (1 - w_j)/2`` where a flank of output set k meets firing level w_j}. (With degrees
summing to 1 the crossings and one sign of the level points are redundant; they are kept so
the set stays a superset of the kinks.) Evaluating the aggregate at the sorted candidates and
integrating each linear segment exactly gives the exact centroid, with no output
discretisation (``n_out=None``, default). With ``n_out`` set, the aggregate is instead sampled on
``n_out`` uniform output points and treated as linear between samples (what scikit-fuzzy's
``defuzz(..., 'centroid')`` and sampled-universe toolboxes such as MATLAB's, 101 points by
default, compute); this exists to reproduce such references, not for accuracy.

``FuzzyMap`` tabulates the centroid on ``n_table`` uniform nodes over [-sigma_max, sigma_max]
(only the half sigma >= 0 is computed; the other half follows from oddness, which is therefore
exact in floating point) and evaluates by linear interpolation. With the default 2001 nodes the
interpolation error is below 3e-6 * u_max (largest near |sigma| = sigma_max; it scales as
1/n_table^2), and the table's own slope at 0 is about 0.3 % below ``gain_at_zero``. Build time
is a few ms for the exact centroid; with ``n_out`` it grows as n_table * n_out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Integral, Real

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["FuzzyMap", "FuzzyParamError", "FuzzyParams"]

# Normalised centres of the input sets NB, NS, Z, PS, PB and of their consequents VB, B, M, S, VS.
_IN_CENTRES = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
_OUT_CENTRES = -_IN_CENTRES
_HALF_WIDTH = 0.5
# Breakpoints of the aggregate that do not depend on the firing levels: output vertices and the
# crossings of adjacent output triangles (value 0.5).
_FIXED_BREAKS = np.array([-1.0, -0.75, -0.5, -0.25, 0.0, 0.25, 0.5, 0.75, 1.0])


class FuzzyParamError(ValueError):
    """Invalid ``FuzzyParams`` field; the message names the field, the value and the rule."""


def _bad(field: str, value: object, rule: str) -> FuzzyParamError:
    return FuzzyParamError(f"FuzzyParams.{field} = {value!r} is invalid: {rule}")


def _positive_float(field: str, value: object) -> float:
    rule = "must be a finite real number > 0"
    if isinstance(value, bool) or not isinstance(value, Real):
        raise _bad(field, value, rule)
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise _bad(field, value, rule)
    return v


@dataclass(frozen=True)
class FuzzyParams:
    """Parameters of the fuzzy robust term.

    Attributes:
        sigma_max: input universe half-width [m/s^2], > 0.
        u_max: output universe half-width [V], > 0 (|U_c| stays below 5/6 of it).
        n_table: lookup-table nodes over [-sigma_max, sigma_max]; int >= 5 with
            ``(n_table - 1) % 4 == 0`` so that the input breakpoints (0, +-sigma_max/2,
            +-sigma_max) are nodes.
        n_out: ``None`` (default) for the exact centroid, or an int >= 3 to sample the output
            universe on that many uniform points (reproduces sampled-universe references).
    """

    sigma_max: float
    u_max: float
    n_table: int = 2001
    n_out: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma_max", _positive_float("sigma_max", self.sigma_max))
        object.__setattr__(self, "u_max", _positive_float("u_max", self.u_max))
        n = self.n_table
        if isinstance(n, bool) or not isinstance(n, Integral) or n < 5 or (n - 1) % 4:
            raise _bad("n_table", n, "must be an int >= 5 with (n_table - 1) % 4 == 0")
        object.__setattr__(self, "n_table", int(n))
        m = self.n_out
        if m is not None:
            if isinstance(m, bool) or not isinstance(m, Integral) or m < 3:
                raise _bad("n_out", m, "must be None (exact centroid) or an int >= 3")
            object.__setattr__(self, "n_out", int(m))


def _centroid_normalised(x: NDArray[np.float64], n_out: int | None) -> NDArray[np.float64]:
    """Mamdani centroid y(x) in normalised units for normalised inputs ``x`` (1-D, any values)."""
    x = np.clip(np.asarray(x, dtype=np.float64), -1.0, 1.0)
    # Firing degrees (N, 5); clipping makes the NB/PB shoulders plain triangles.
    w = np.maximum(0.0, 1.0 - np.abs(x[:, None] - _IN_CENTRES) / _HALF_WIDTH)
    if n_out is None:
        # Where an output flank meets a firing level: c_k +- (1 - w_j) / 2, for all k, j.
        off = (_HALF_WIDTH * (1.0 - w))[:, :, None]  # (N, 5, 1)
        level = np.concatenate((_OUT_CENTRES - off, _OUT_CENTRES + off), axis=2)
        y = np.concatenate(
            (
                np.broadcast_to(_FIXED_BREAKS, (x.size, _FIXED_BREAKS.size)),
                level.reshape(x.size, -1),
            ),
            axis=1,
        )
        y = np.sort(np.clip(y, -1.0, 1.0), axis=1)
    else:
        y = np.linspace(-1.0, 1.0, n_out)[None, :]
    # Aggregate max_k min(w_k, T_k(y)) at the breakpoints / samples.
    f = np.zeros(np.broadcast_shapes(y.shape, (x.size, 1)))
    for k, c in enumerate(_OUT_CENTRES):
        t = np.maximum(0.0, 1.0 - np.abs(y - c) / _HALF_WIDTH)
        np.maximum(f, np.minimum(w[:, k : k + 1], t), out=f)
    # Exact integrals of the piecewise-linear aggregate: area and first moment.
    y0, y1 = y[:, :-1], y[:, 1:]
    f0, f1 = f[:, :-1], f[:, 1:]
    dy = y1 - y0
    area = np.sum(dy * (f0 + f1), axis=1) * 0.5
    moment = np.sum(dy * (f0 * (2.0 * y0 + y1) + f1 * (y0 + 2.0 * y1)), axis=1) / 6.0
    return moment / area  # area > 0: some rule always fires with degree >= 0.5


class FuzzyMap:
    """Tabulated fuzzy robust term ``U_c = FuzzyMap(params)(sigma)``.

    ``__call__`` is pure-Python scalar code (no numpy per call); ``evaluate`` is the vectorised
    equivalent; ``exact`` computes the centroid directly, without the table.
    """

    __slots__ = (
        "params",
        "saturation",
        "gain_at_zero",
        "_inv_h",
        "_nm1",
        "_y",
        "_d",
        "_half_sigma",
        "_half_u",
    )

    def __init__(self, params: FuzzyParams) -> None:
        self.params = params
        s, u = params.sigma_max, params.u_max
        n_half = (params.n_table - 1) // 2  # intervals on [0, sigma_max]
        x = np.linspace(0.0, 1.0, n_half + 1)
        yt = u * _centroid_normalised(x, params.n_out)
        yt[0] = 0.0  # exact by symmetry; removes rounding residue
        self._half_sigma = s * x
        self._half_u = yt
        self._inv_h = n_half / s
        self._nm1 = float(n_half)
        self._y = yt.tolist()
        self._d = np.diff(yt).tolist()
        #: Output magnitude for |sigma| >= sigma_max [V]; 5/6 u_max (also with n_out, when the
        #: VS vertices -u_max, -u_max/2 are output samples).
        self.saturation = -float(yt[-1])
        #: Slope dU_c/dsigma at sigma = 0 of the untabulated map [V/(m/s^2)]; -1.5 u_max/sigma_max
        #: for the exact centroid (sampled n_out=101: -1.48). Richardson-extrapolated one-sided
        #: difference (U_c is odd, U_c(0) = 0), relative accuracy ~1e-10.
        h = 1e-6
        g1, g2 = _centroid_normalised(np.array([h, 2.0 * h]), params.n_out) / np.array([h, 2 * h])
        self.gain_at_zero = float(2.0 * g1 - g2) * u / s

    def __call__(self, sigma: float) -> float:
        """U_c [V] at sigma [m/s^2], by linear interpolation of the table. NaN gives NaN."""
        if sigma < 0.0:
            t = -sigma * self._inv_h
            if t < self._nm1:
                i = int(t)
                return -(self._y[i] + self._d[i] * (t - i))
            return self.saturation
        t = sigma * self._inv_h
        if t < self._nm1:
            i = int(t)
            return self._y[i] + self._d[i] * (t - i)
        if t >= self._nm1:
            return -self.saturation
        return math.nan

    def evaluate(self, sigmas: ArrayLike) -> NDArray[np.float64]:
        """Vectorised ``__call__``: U_c [V] at sigmas [m/s^2] (np.interp on the table)."""
        s = np.asarray(sigmas, dtype=np.float64)
        out = np.interp(np.abs(s), self._half_sigma, self._half_u)
        return np.where(s < 0.0, -out, out)

    def exact(self, sigmas: ArrayLike) -> NDArray[np.float64]:
        """Mamdani centroid U_c [V] at sigmas [m/s^2] computed directly (no table)."""
        s = np.asarray(sigmas, dtype=np.float64)
        p = self.params
        return p.u_max * _centroid_normalised(s.ravel() / p.sigma_max, p.n_out).reshape(s.shape)

    @property
    def table_sigma(self) -> NDArray[np.float64]:
        """Table nodes over [-sigma_max, sigma_max] [m/s^2] (copy)."""
        return np.concatenate((-self._half_sigma[:0:-1], self._half_sigma))

    @property
    def table_u(self) -> NDArray[np.float64]:
        """Table values U_c at ``table_sigma`` [V] (copy)."""
        return np.concatenate((-self._half_u[:0:-1], self._half_u))

    def __repr__(self) -> str:
        return f"FuzzyMap({self.params!r})"
