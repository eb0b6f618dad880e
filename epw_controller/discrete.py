"""The sampled loop linearised about the cruise: eigenvalues and the largest stable Ts.

At cruise (reference speed v constant, straight, grade tan ψ constant) the closed loop is
time-invariant in error coordinates, so one sample of it is a map x_{k+1} = F(x_k) with a
fixed point x*. Its state:

* the plant's 8 states: wheel angle errors δα = α - α_ref (rad), rim speeds S' (m/s),
  i_d, i_q (A) of both motors;
* the controller's memory: the last speed errors and speeds of its differentiator (m/s),
  the e'' low-pass (m/s², when ``accel_filter_tau`` > 0), ifsmc's integral voltages (V),
  the wheel observer's state (``observer_bandwidth`` > 0: per wheel the position relative to
  the reference (m), speed (m/s) and disturbance acceleration (m/s²), then both wheels' last
  model accelerations);
* with one sample of delay (``delay`` = 1): the command in flight (v_d, v_q of both motors,
  V), which is also what ``delay_compensation`` predicts the currents under; with
  ``delay_correction`` > 0 then the predictor's one-sample predictions of the currents and
  its mean one-sample error (A: i_d, i_q right, i_d, i_q left, each).

F is the project's own code: ``SlidingModeController.update`` on the measurement, then the
plant's ``epw_plant.model.dynamics`` integrated over Ts under the held voltages by RK4 with
``substeps`` sub-steps (``SIMULATOR``: the paper scenario's 2, what the SIL and the campaigns
integrate; ``EXACT``: 64, converged to the zero-order-hold plant). The fixed point comes from
``scipy.optimize.root``, the Jacobian J = ∂F/∂x from central differences, and the loop is
stable at Ts iff the spectral radius ρ(J) < 1 (scipy.linalg.eigvals).

The robust terms: the fuzzy map is piecewise linear, its slope at the fixed point's σ is
what the linearisation sees. SMC's relay has no derivative: in its sampled chattering
(σ alternating sign about the sliding surface every sample) a relay of ±U over σ = ±A acts as
the gain U/A; the loop with the relay replaced by the gain that moves σ to zero in one
sample, K = 1/(G Ts) with G = R P φ_f/(L_q a) (the nominal surface gain), is what
``smc_gain`` means for the linear analysis (``relay_gain``). Pure: no middleware.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy import linalg, optimize

from epw_controller.smc import Command, ControllerParams, Measurement, SlidingModeController
from epw_core.scenario_file import paper_default
from epw_plant.model import PlantModel, dynamics
from epw_plant.params import EPWParams

SIMULATOR = paper_default("plant", "substeps")  # RK4 sub-steps of the SIL and campaigns
EXACT = 64  # RK4 sub-steps: converged to the zero-order-hold plant
Array = NDArray[np.float64]
_INERTIA_SCALE = paper_default("plant", "inertia_scale")
OBSERVER_STATES = 8  # the wheel observer's (S, S', d) per wheel and last model accelerations


@dataclass(frozen=True)
class Cruise:
    """The operating point: rim speed ``speed`` (m/s), grade ``grade`` (tan ψ)."""

    speed: float = 2.3
    grade: float = 0.0


class CruiseVoltage(NamedTuple):
    """The steady state that holds a cruise: q current (A), d and q voltages and |v_dq| (V)."""

    i_q: float
    v_d: float
    v_q: float
    magnitude: float


def cruise_voltage(plant: EPWParams, cruise: Cruise) -> CruiseVoltage:
    """What the true ``plant`` needs per motor to hold ``cruise`` straight ahead: the
    steady state (i_d = 0, every derivative 0) of its model, solved with scipy.  If
    ``magnitude`` exceeds the inverter's limit, no law can hold that cruise."""
    m = PlantModel(plant, _INERTIA_SCALE, lambda _t: cruise.grade)
    v = cruise.speed

    def residual(z: Array) -> list[float]:
        i_q, v_d, v_q = (float(x) for x in z)
        dx = dynamics(0.0, [0.0, v, 0.0, v, 0.0, 0.0, i_q, i_q], (v_d, v_d, v_q, v_q), m)
        return [dx[1], dx[4], dx[6]]

    i_q, v_d, v_q = (float(x) for x in optimize.fsolve(residual, [1.0, 0.0, 100.0]))
    return CruiseVoltage(i_q, v_d, v_q, math.hypot(v_d, v_q))


def relay_gain(model: EPWParams, ts: float) -> float:
    """SMC's relay as a gain (V/(m/s²)) in the linear analysis: 1/(G Ts), σ to zero in one
    sample on the nominal plant (module doc)."""
    g = model.R * model.P * model.phi_f / (model.L_q * model.a)
    return 1.0 / (g * ts)


class SampledLoop:
    """One sample of the closed loop at cruise as a map of the state vector (module doc)."""

    def __init__(self, plant: EPWParams, model: EPWParams, ctl: ControllerParams, ts: float,
                 cruise: Cruise = Cruise(), delay: int = 0, substeps: int = SIMULATOR,
                 inertia_scale: float = _INERTIA_SCALE) -> None:
        if delay not in (0, 1):
            raise ValueError(f"delay={delay!r}: must be 0 or 1 sample")
        self.ts, self.delay, self.substeps = float(ts), delay, substeps
        self.cruise = cruise
        self.plant = PlantModel(plant, inertia_scale, lambda _t: cruise.grade)
        self.R_p, self.R_m = plant.R, model.R
        self.ctl = SlidingModeController(model, ctl, ts)
        if ctl.kind == "smc":  # the relay as its sampled gain (module doc)
            k = relay_gain(model, ts)
            self.ctl.robust = lambda sigma: -k * sigma  # type: ignore[method-assign]
        self.filtered = ctl.accel_filter_tau > 0
        self.integral = ctl.kind == "ifsmc"
        self.observed = ctl.observer_bandwidth > 0
        self.corrected = bool(delay and ctl.delay_compensation and ctl.delay_correction > 0)
        n = (8 + 4 + (2 if self.filtered else 0) + (2 if self.integral else 0)
             + (OBSERVER_STATES if self.observed else 0))
        self.n = n + (4 if delay else 0) + (8 if self.corrected else 0)
        self.w_ref = cruise.speed / self.R_m  # the reference wheel speed (rad/s)

    # --- the map ------------------------------------------------------------------------
    def step(self, x: Sequence[float] | Array) -> Array:
        """x_{k+1} from x_k (the layout in the module doc)."""
        x = list(map(float, x))
        ctl = self.ctl
        d_alpha, v, i_d, i_q = x[0:2], x[2:4], x[4:6], x[6:8]
        ctl._prev = (x[8], x[9], x[10], x[11])
        j = 12
        if self.filtered:
            ctl._e_acc = [x[j], x[j + 1]]
            j += 2
        if self.integral:
            ctl._u_int = [x[j], x[j + 1]]
            j += 2
        if self.observed:
            assert ctl._observer is not None
            ctl._observer.state = x[j:j + OBSERVER_STATES]
            j += OBSERVER_STATES
        pending = None
        if self.delay:
            pending = x[j:j + 4]
            ctl._sent = deque([Command((pending[0], pending[1]), (pending[2], pending[3]),
                                       (0.0, 0.0))])
            j += 4
        if self.corrected:
            ctl._one_step = x[j:j + 4]
            ctl._pred_err = x[j + 4:j + 8]
        meas = Measurement((d_alpha[0], d_alpha[1]), (v[0] / self.R_p, v[1] / self.R_p),
                           (i_d[0], i_d[1]), (i_q[0], i_q[1]))
        w = self.w_ref
        ref = ((0.0, 0.0), (w, w), (0.0, 0.0))
        cmd = ctl.update(meas, ref, ref)
        u = ((pending[0], pending[1], pending[2], pending[3]) if pending is not None
             else (cmd.v_d[0], cmd.v_d[1], cmd.v_q[0], cmd.v_q[1]))
        y = self._integrate([d_alpha[0] * self.R_p, v[0], d_alpha[1] * self.R_p, v[1],
                             i_d[0], i_d[1], i_q[0], i_q[1]], u)
        shift = w * self.ts  # the reference angle advances by this over the sample
        out = [y[0] / self.R_p - shift, y[2] / self.R_p - shift, y[1], y[3],
               y[4], y[5], y[6], y[7], *ctl._prev]
        if self.filtered:
            out += ctl._e_acc
        if self.integral:
            out += ctl._u_int
        if self.observed:
            assert ctl._observer is not None
            o = list(ctl._observer.state or ())
            o[0] -= shift * self.R_m  # positions in reference coordinates, like δα
            o[3] -= shift * self.R_m
            out += o
        if self.delay:
            out += [cmd.v_d[0], cmd.v_d[1], cmd.v_q[0], cmd.v_q[1]]
        if self.corrected:
            out += [*(ctl._one_step or ()), *ctl._pred_err]
        return np.array(out)

    def _integrate(self, s: list[float], u: tuple[float, float, float, float]) -> list[float]:
        """The plant over one sample under held voltages ``u`` (RK4, ``substeps``)."""
        m, n = self.plant, self.substeps
        h = self.ts / n
        y: Array = np.array(s, dtype=float)
        f: Callable[[Array], Array] = lambda z: np.array(dynamics(0.0, list(z), u, m))  # noqa: E731
        for _ in range(n):
            k1 = f(y)
            k2 = f(y + 0.5 * h * k1)
            k3 = f(y + 0.5 * h * k2)
            k4 = f(y + h * k3)
            y = y + h / 6.0 * (k1 + 2.0 * (k2 + k3) + k4)
        return y.tolist()

    # --- fixed point, Jacobian, eigenvalues ----------------------------------------------
    def guess(self) -> Array:
        """A start for the fixed point: on the reference, currents of the torque balance."""
        v = self.cruise.speed
        x = np.zeros(self.n)
        x[2:4] = v
        x[10:12] = v
        x[6:8] = 1.0  # A, of the order of the cruise current; the root finder does the rest
        if self.observed:
            j = 12 + (2 if self.filtered else 0) + (2 if self.integral else 0)
            x[j + 1] = x[j + 4] = v  # the observed speeds
        if self.corrected:
            j = self.n - 8
            x[j + 1] = x[j + 3] = 1.0  # the one-sample predictions of i_q (A)
        return x

    def fixed_point(self) -> Array:
        """x* = F(x*) (scipy.optimize.root from ``guess``, refined by the map)."""
        x0 = self.guess()
        scale = self._scale()
        sol = optimize.root(lambda z: (self.step(z * scale) - z * scale) / scale, x0 / scale,
                            method="hybr", options={"xtol": 1e-13})
        x = sol.x * scale
        res = np.max(np.abs(self.step(x) - x) / scale)
        if not res < 1e-7:
            raise RuntimeError(f"no fixed point at Ts={self.ts:g} s (residual {res:.3g})")
        return x

    def _scale(self) -> Array:
        """Typical sizes of the states (for the root finder and the differences)."""
        s = np.ones(self.n)
        s[0:2] = 1e-3 / self.R_p
        s[2:4] = 1.0
        s[8:12] = 1.0
        if self.observed:
            j = 12 + (2 if self.filtered else 0) + (2 if self.integral else 0)
            s[j] = s[j + 3] = 1e-3  # the observed positions relative to the reference (m)
        if self.delay:
            j = self.n - 4 - (8 if self.corrected else 0)
            s[j:j + 4] = 10.0
        return s

    def jacobian(self, x: Array | None = None, rel: float = 1e-6) -> Array:
        """∂F/∂x at ``x`` (default: the fixed point), central differences."""
        x = self.fixed_point() if x is None else x
        h = rel * self._scale()
        jac = np.empty((self.n, self.n))
        for i in range(self.n):
            dx = np.zeros(self.n)
            dx[i] = h[i]
            jac[:, i] = (self.step(x + dx) - self.step(x - dx)) / (2.0 * h[i])
        return jac

    def eigenvalues(self) -> Array:
        """The discrete closed loop's eigenvalues at the fixed point."""
        return linalg.eigvals(self.jacobian())

    def spectral_radius(self) -> float:
        """max |λ| of the linearised sampled loop (< 1: stable)."""
        return float(np.max(np.abs(self.eigenvalues())))


def largest_stable_ts(make: Callable[[float], SampledLoop], lo: float, hi: float,
                      step: float = 1e-4, tol: float = 1e-5) -> tuple[float | None, list]:
    """The largest Ts in [lo, hi] (s) below which the loop ``make(ts)`` is stable at every
    scanned ``step`` (then bisected to ``tol``); None if unstable at ``lo``. Also returns the
    scan [(ts, ρ)]."""
    scan = []
    prev_ok = None
    for ts in np.arange(lo, hi + step / 2, step):
        rho = _rho(make, float(ts))
        scan.append((float(ts), rho))
        if not rho < 1.0:
            if prev_ok is None:
                return None, scan
            a, b = prev_ok, float(ts)
            while b - a > tol:
                mid = 0.5 * (a + b)
                a, b = (mid, b) if _rho(make, mid) < 1.0 else (a, mid)
            return a, scan
        prev_ok = float(ts)
    return hi, scan


def _rho(make: Callable[[float], SampledLoop], ts: float) -> float:
    try:
        return make(ts).spectral_radius()
    except RuntimeError:
        return float("inf")  # no fixed point: the loop has no cruise


def with_kind(ctl: ControllerParams, kind: str) -> ControllerParams:
    """``ctl`` with another robust term."""
    return dataclasses.replace(ctl, kind=kind)
