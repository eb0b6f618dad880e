"""Free driving: smooth, limited per-wheel references from velocity commands (``/epw/cmd_vel``).

A command (v m/s, ω rad/s; REP-103, ω > 0 turns left) is shaped in three stages, sample by
sample, with one shared bandwidth ω_n for both channels:

1. **Target projection.** (v, ω) is scaled by one factor k ∈ (0, 1] onto the feasible set
   ``|v| ≤ v_max, |ω| ≤ omega_max, |v| + (L/2)|ω| ≤ wheel_speed_max``: the commanded arc
   (curvature ω/v) is kept, the chair just drives it slower. The set is convex.
2. **Synchronised rate limiter.** The held input u = (u_v, u_ω) moves on the straight line
   towards the target, by at most ``r_v Ts`` in u_v and ``r_ω Ts`` in u_ω per sample. Every new
   u is a convex combination of the old u and a feasible target, so u stays feasible.
3. **Critically damped smoother**, ZOH-exact: a' = ω_n² (u - v) - 2 ω_n a per channel, with
   position integrated in the same matrix exponential (state s, v, a), so positions, velocities
   and accelerations are exact samples of one continuous trajectory (no quadrature error).

Why this and not a time-optimal jerk-limited profile: the smoother is linear with a
non-negative impulse response h(t) = ω_n² t e^(-ω_n t) of unit area, so v(t) is a weighted
average of past inputs. Hence no overshoot, and, because both channels share h, the wheel
speeds v ± (L/2)ω are weighted averages of u_v ± (L/2)u_ω: the coupled wheel-speed bound (the
drive-voltage limit) holds at every instant, which two independent nonlinear profiles cannot
guarantee. It never chatters near the target and is the same construction as ``steering.py``.
The price is latency: for the same jerk bound it lags more (≈ 2/ω_n) than a jerk-limited
profile.

Bounds (exact, not asymptotic; see ``_gains``): with a = Σ Δu_k h(t - t_k) and
j = Σ Δu_k h'(t - t_k), |Δu_k| ≤ r Ts gives |a| ≤ r G_a and |j| ≤ r G_j, with
G_a = 1 + ω_n Ts/e and G_j = 2 ω_n/e + ω_n² Ts (1 + e⁻²) (Riemann sums of the unimodal h, |h'|).
So r = accel_max / G_a, and ω_n is the largest bandwidth with accel_max G_j/G_a ≤ jerk_max
(and the same for the yaw channel); for Ts → 0, ω_n → e jerk_max / (2 accel_max).
A plain ramp reaches a_max/G_a; the jerk bound is only reached on an acceleration reversal
(a start from rest peaks at half of it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from scipy.linalg import expm

from epw_core.errors import EpwError
from epw_core.validate import in_range, is_number, is_real, number, positive
from epw_trajectory.differential import WheelReference


class FreeDriveError(EpwError):
    """A bad free-drive parameter, setting or command (names field, value and rule)."""


_UNITS = {
    "v_max": "m/s",
    "accel_max": "m/s^2",
    "jerk_max": "m/s^3",
    "omega_max": "rad/s",
    "yaw_accel_max": "rad/s^2",
    "yaw_jerk_max": "rad/s^3",
    "wheel_speed_max": "m/s",
    "timeout": "s",
}


@dataclass(frozen=True)
class FreeDriveParams:
    """Limits of the free-drive shaper (all finite and > 0).

    Defaults for the Table-1 chair on a 120 V drive: straight on at 2.3 m/s needs ≈109 V on the
    flat and ≈117 V on a 10 % grade (i_d = 0), so the faster wheel is capped at 2.3 m/s as well
    (``wheel_speed_max``): turning at full speed slows the chair instead of saturating the
    inverter. ``tests/test_freedrive.py`` checks the voltage along aggressive manoeuvres.
    """

    v_max: float = 2.3  # m/s, |v| of the centre
    accel_max: float = 1.0  # m/s^2, |dv/dt|
    jerk_max: float = 3.0  # m/s^3, |d²v/dt²|
    omega_max: float = 1.5  # rad/s, |ω|
    yaw_accel_max: float = 2.0  # rad/s^2, |dω/dt|
    yaw_jerk_max: float = 6.0  # rad/s^3, |d²ω/dt²|
    wheel_speed_max: float = 2.3  # m/s, |v| + (L/2)|ω| (faster wheel)
    timeout: float = 0.5  # s, stale-command watchdog (simulated time)

    def __post_init__(self) -> None:
        for f in fields(self):
            positive(f"free-drive {f.name}", getattr(self, f.name), unit=_UNITS[f.name],
                     error=FreeDriveError)


def _gains(omega_n: float, ts: float) -> tuple[float, float]:
    """(G_a, G_j): bounds of Ts Σ h(t - kTs) and Ts Σ |h'(t - kTs)| over all t."""
    e = math.e
    return 1.0 + omega_n * ts / e, 2.0 * omega_n / e + omega_n * omega_n * ts * (1.0 + e**-2)


def bandwidth(params: FreeDriveParams, ts: float) -> float:
    """Largest smoother bandwidth ω_n (rad/s) whose jerk bounds hold at sample period ts (s)."""
    rho = min(params.jerk_max / params.accel_max, params.yaw_jerk_max / params.yaw_accel_max)
    # G_j / G_a = rho  <=>  c Ts ω² + (2 - rho Ts)/e ω - rho = 0; stable form of the + root
    c = 1.0 + math.e**-2
    b = (2.0 - rho * ts) / math.e
    return 2.0 * rho / (b + math.sqrt(b * b + 4.0 * c * ts * rho))


def _transition(omega_n: float, ts: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Exact ZOH transition of (s, v, a) over ts: (row-major 3x3 Φ, input column Γ)."""
    w = omega_n
    A = np.zeros((4, 4))
    A[0, 1] = 1.0
    A[1, 2] = 1.0
    A[2, 1] = -w * w
    A[2, 2] = -2.0 * w
    A[2, 3] = w * w
    E = expm(A * ts)
    phi = tuple(float(E[i, j]) for i in range(3) for j in range(3))
    # structural identities, exact rather than to rounding: s does not feed back (column
    # (1, 0, 0)), and the rest state v = u, a = 0 advances s by exactly u·Ts
    phi = (1.0, phi[1], phi[2], 0.0, phi[4], phi[5], 0.0, phi[7], phi[8])
    gamma = (ts - phi[1], 1.0 - phi[4], -phi[7])
    return phi, gamma


def _finite(name: str, value: float, unit: str) -> float:
    if is_number(value):
        return float(value)
    if not is_real(value):
        raise FreeDriveError(f"free-drive command {name}={value!r}: must be a number ({unit})")
    raise FreeDriveError(f"free-drive command {name}={value!r} {unit}: must be finite")


class FreeDriveGenerator:
    """Sample-by-sample wheel references from (v, ω) commands.

    Same interface as :class:`epw_trajectory.differential.ReferenceGenerator`:
    ``step(v_cmd, w_cmd)`` takes the command of sample k (held over [t_k, t_k+1]) and returns
    the references at k and k+1; ``current`` is the one at k. Right wheel = centre + (L/2)θ,
    v_r = v + (L/2)ω, a_r = a + (L/2)ω' (left: minus). Starts at rest at t0 (s).
    """

    def __init__(
        self,
        params: FreeDriveParams,
        track_width: float,
        ts: float,
        t0: float = 0.0,
    ) -> None:
        self.p = params
        for name, val, unit in (("track_width", track_width, "m"), ("ts", ts, "s")):
            if not in_range(val, 0.0, lo_open=True):
                raise FreeDriveError(f"free-drive {name}={val!r} {unit}: must be finite and > 0")
        number("free-drive t0", t0, unit="s", error=FreeDriveError)
        self.ts = float(ts)
        self.t0 = float(t0)
        self.half_track = 0.5 * float(track_width)
        self.omega_n = bandwidth(self.p, self.ts)
        g_a, _ = _gains(self.omega_n, self.ts)
        self._du = (self.p.accel_max / g_a * self.ts, self.p.yaw_accel_max / g_a * self.ts)
        self._phi, self._gamma = _transition(self.omega_n, self.ts)
        self.k = 0
        self.lin = (0.0, 0.0, 0.0)  # centre distance s (m), v (m/s), a (m/s^2)
        self.yaw = (0.0, 0.0, 0.0)  # heading θ (rad), ω (rad/s), ω' (rad/s^2)
        self.u = (0.0, 0.0)  # held, rate-limited input (m/s, rad/s)
        self._last: tuple[float, float, float] | None = None  # (v, ω, t) of the watchdog
        self._current = self._reference()

    # --- state -----------------------------------------------------------------------------
    @property
    def current(self) -> WheelReference:
        """The reference at the present sample k."""
        return self._current

    @property
    def t(self) -> float:
        """Time of sample k (s)."""
        return self.t0 + self.k * self.ts

    @property
    def v(self) -> float:
        """Centre speed at sample k (m/s)."""
        return self.lin[1]

    @property
    def omega(self) -> float:
        """Yaw rate at sample k (rad/s)."""
        return self.yaw[1]

    @property
    def wheel_bounds(self) -> dict[str, float]:
        """Guaranteed per-wheel bounds: speed (m/s), acceleration (m/s²), jerk (m/s³)."""
        p, h = self.p, self.half_track
        g_a, g_j = _gains(self.omega_n, self.ts)
        speed = min(p.wheel_speed_max, p.v_max + h * p.omega_max)
        accel = p.accel_max + h * p.yaw_accel_max
        jerk = (p.accel_max + h * p.yaw_accel_max) * g_j / g_a
        return {"speed": speed, "accel": accel, "jerk": jerk}

    def _reference(self) -> WheelReference:
        h = self.half_track
        (s, v, a), (th, w, dw) = self.lin, self.yaw
        return WheelReference(
            self.t, (s + h * th, s - h * th), (v + h * w, v - h * w), (a + h * dw, a - h * dw)
        )

    # --- shaping ---------------------------------------------------------------------------
    def limit_target(self, v_cmd: float, w_cmd: float) -> tuple[float, float]:
        """The command scaled onto the feasible set, keeping its curvature (m/s, rad/s)."""
        v_cmd = _finite("v", v_cmd, "m/s")
        w_cmd = _finite("omega", w_cmd, "rad/s")
        p = self.p
        av, aw = abs(v_cmd), abs(w_cmd)
        k = 1.0
        if av > p.v_max:
            k = p.v_max / av
        if aw * k > p.omega_max:
            k = p.omega_max / aw
        wheel = av + self.half_track * aw
        if wheel * k > p.wheel_speed_max:
            k = p.wheel_speed_max / wheel
        return v_cmd * k, w_cmd * k

    def step(self, v_cmd: float, w_cmd: float) -> tuple[WheelReference, WheelReference]:
        """Take the command of sample k (m/s, rad/s); return the references at k and k+1."""
        tv, tw = self.limit_target(v_cmd, w_cmd)
        uv, uw = self.u
        dv, dw = tv - uv, tw - uw
        frac = 1.0
        if abs(dv) > self._du[0]:
            frac = self._du[0] / abs(dv)
        if abs(dw) * frac > self._du[1]:
            frac = self._du[1] / abs(dw)
        # frac == 1 lands exactly on the target (no rounding drift of the held input)
        self.u = (tv, tw) if frac == 1.0 else (uv + frac * dv, uw + frac * dw)
        self.lin = self._propagate(self.lin, self.u[0])
        self.yaw = self._propagate(self.yaw, self.u[1])
        now = self._current
        self.k += 1
        self._current = self._reference()
        return now, self._current

    def _propagate(
        self, x: tuple[float, float, float], u: float
    ) -> tuple[float, float, float]:
        f = self._phi
        g = self._gamma
        s, v, a = x
        return (
            s + f[1] * v + f[2] * a + g[0] * u,
            f[4] * v + f[5] * a + g[1] * u,
            f[7] * v + f[8] * a + g[2] * u,
        )

    # --- stale-command watchdog ------------------------------------------------------------
    def command(self, v_cmd: float, w_cmd: float, t: float) -> None:
        """Record a command (m/s, rad/s) received at simulated time t (s) for :meth:`target`."""
        v_cmd = _finite("v", v_cmd, "m/s")
        w_cmd = _finite("omega", w_cmd, "rad/s")
        t = _finite("t", t, "s")
        self._last = (v_cmd, w_cmd, t)

    def stale(self, t: float) -> bool:
        """True if no command was recorded within ``timeout`` of simulated time t (s).

        A clock that jumped back by more than ``timeout`` (a restarted simulation) also counts.
        """
        t = _finite("t", t, "s")
        if self._last is None:
            return True
        age = t - self._last[2]
        return not -self.p.timeout <= age <= self.p.timeout

    def target(self, t: float) -> tuple[float, float]:
        """The last recorded command at simulated time t (s), or (0, 0) once it is stale."""
        if self.stale(t) or self._last is None:
            return 0.0, 0.0
        return self._last[0], self._last[1]

    def step_at(self, t: float) -> tuple[WheelReference, WheelReference]:
        """``step(*target(t))``: one sample driven by the watchdog-guarded command."""
        return self.step(*self.target(t))
