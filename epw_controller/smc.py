"""Sliding-mode position control of both wheels through the q-axis voltage (paper section 3).

Per wheel, e = S - S_ref (m). Relative degree 3 from v_q to S, so the surface is
``σ = k² e + 2 k e' + e''`` (m/s²) and σ' contains e''' (docs/model.md: eq. 20-24/30 write second
derivatives where third ones belong). With Je S''' + Ce S'' = (R P φ_f / L_q)(v_q - R_s i_q -
P Ω (φ_f + L_d i_d)) (non-salient reading of eq. 20, slope torque unmodelled), the corrected
eq. (24)/(30) per wheel pair is::

    v_q = L_q/(R P φ_f) (Je (j_ff - k² e' - 2k e'') + c S'') + R_s i_q
          + (P φ_f + P L_d i_d) S'/(σ R) + U_c(σ)

and eq. (31) v_d = -P Ω L_q i_q. ``U_c`` is ``-U sgn(σ)`` (``smc``, eq. 25/26) or the Table 2
fuzzy map (``fsmc``); ``ifsmc`` adds to the fuzzy map an integral of σ with anti-windup at
the inverter limit (``epw_controller.integral``, docs/ifsmc.md).

The controller sees only what a drive measures: wheel angles and speeds
(encoders) and the d-q currents. It does not see the slope, the plant's inertia, nor its
acceleration: S'' and e'' are obtained by differentiating the measured speed over one sample,
e''_k = (e'_k - e'_{k-1}) / Ts (optionally low-passed with ``accel_filter_tau``). That estimate
contains the slope's effect, so the steady grade is rejected without a model of it; only its
rate of change and model errors are left to U_c. With ``observer_bandwidth`` > 0 the speeds
and accelerations come instead from a tracking observer of each wheel driven by the measured
q currents (``epw_controller.observer``), which keeps encoder quantisation out of them. The
reference jerk j_ff is the mean over the coming hold interval, (a_ref(k+1) - a_ref(k)) / Ts.

A drive with a computation delay of d samples (``sensors.delay_samples`` in the plant) applies
this command d samples late. ``delay_compensation`` = d makes the law act on the d-q currents
the nominal motor reaches by then (``predict_currents``: the motor ODE of ``epw_plant.pmsm``
under the commands still in flight; ``delay_correction`` adds the mean of that model's
one-sample error). Without it one sample of delay diverges in the cruise: at ω_e Ts ≈ 1.8 rad
the decoupling terms act on currents that have turned on since. ifsmc may apply a share of
eq. (31) (``ifsmc_decoupling``) and a d-current feedback v_d -= K_d i_d (``ifsmc_id_gain``),
which keeps i_d near zero when the nominal L_q is wrong (docs/ifsmc.md).

Gains (defaults): k = 20 1/s puts the error dynamics e'' + 2k e' + k² e = σ at a double pole of
-20 rad/s, ten times slower than the surface loop. The surface loop is σ' ≈ -G·K·σ with
G = R P φ_f / (L_q a) ≈ 62 (m/s³)/V and K the fuzzy map's gain at zero, 1.5 u_max/σ_max;
fuzzy universes σ ∈ ±2 m/s², U_c ∈ ±6 V give K = 4.5 V/(m/s²), G·K·Ts ≈ 0.28 at 1 ms:
stable with margin even when the plant's inertia is halved (G doubles). The map saturates at
5/6 u_max = 5 V, far above what the grade's rate of change needs (≈ 0.02 V). SMC uses U = 3 V,
the same order, so the chattering comparison is like for like.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

from epw_controller.fuzzy import FuzzyMap, FuzzyParams
from epw_controller.integral import integral_step
from epw_controller.observer import WheelObserver, observer_gains
from epw_core.errors import EpwError
from epw_core.scenario_file import paper_default
from epw_core.validate import choice, integer, non_negative, number, positive
from epw_plant.integrator import rk4
from epw_plant.params import EPWParams
from epw_plant.pmsm import PMSM, current_rates

KINDS = ("fsmc", "smc", "ifsmc")
FUZZY_KINDS = ("fsmc", "ifsmc")  # the kinds whose robust term is the Table 2 fuzzy map
_DEFAULTS = paper_default("controller")  # the field defaults' one source


class ControllerError(EpwError):
    """A bad controller parameter."""


@dataclass(frozen=True)
class ControllerParams:
    """Tunables of the SMC/FSMC (defaults: the paper scenario's ``controller`` section)."""

    kind: str = _DEFAULTS["kind"]  # fsmc | smc | ifsmc
    k_right: float = _DEFAULTS["k_right"]  # 1/s, surface gain k1
    k_left: float = _DEFAULTS["k_left"]  # 1/s, surface gain k2
    smc_gain: float = _DEFAULTS["smc_gain"]  # V, U1 = U2 of eq. (25)
    fuzzy_sigma_max: float = _DEFAULTS["fuzzy_sigma_max"]  # m/s², input universe half-width
    fuzzy_u_max: float = _DEFAULTS["fuzzy_u_max"]  # V, output universe half-width
    accel_filter_tau: float = _DEFAULTS["accel_filter_tau"]  # s, speed-error low-pass (0: none)
    delay_compensation: int = _DEFAULTS["delay_compensation"]  # samples of the drive's delay
    integral_gain: float = _DEFAULTS["integral_gain"]  # V/(m/s^2)/s, K_i of ifsmc
    integral_limit: float = _DEFAULTS["integral_limit"]  # V, bound of ifsmc's |u_I|
    v_inverter: float = _DEFAULTS["v_inverter"]  # V, inverter |v_dq| limit, ifsmc anti-windup
    ifsmc_u_max: float = _DEFAULTS["ifsmc_u_max"]  # V, output universe of ifsmc's fuzzy map
    ifsmc_decoupling: float = _DEFAULTS["ifsmc_decoupling"]  # 1, share of eq. (31) ifsmc applies
    ifsmc_id_gain: float = _DEFAULTS["ifsmc_id_gain"]  # V/A, ifsmc's d-current feedback
    observer_bandwidth: float = _DEFAULTS["observer_bandwidth"]  # rad/s, 0: differentiate
    delay_correction: float = _DEFAULTS["delay_correction"]  # 1, predictor error feedback

    def __post_init__(self) -> None:
        choice("controller kind", self.kind, KINDS, error=ControllerError)
        non_negative("controller integral_gain", self.integral_gain, unit="V/(m/s^2)/s",
                     error=ControllerError)
        for name, unit in (("k_right", "1/s"), ("k_left", "1/s"), ("smc_gain", "V"),
                           ("fuzzy_sigma_max", "m/s^2"), ("fuzzy_u_max", "V"),
                           ("integral_limit", "V"), ("v_inverter", "V"), ("ifsmc_u_max", "V")):
            positive(f"controller {name}", getattr(self, name), unit=unit, error=ControllerError)
        non_negative("controller accel_filter_tau", self.accel_filter_tau, unit="s",
                     error=ControllerError)
        integer("controller delay_compensation", self.delay_compensation, lo=0,
                hi=MAX_DELAY_COMPENSATION, error=ControllerError)
        number("controller ifsmc_decoupling", self.ifsmc_decoupling, lo=0.0, hi=1.0,
               error=ControllerError)
        non_negative("controller ifsmc_id_gain", self.ifsmc_id_gain, unit="V/A",
                     error=ControllerError)
        number("controller delay_correction", self.delay_correction, lo=0.0, hi=1.0,
               error=ControllerError)
        non_negative("controller observer_bandwidth", self.observer_bandwidth, unit="rad/s",
                     error=ControllerError)
        if self.observer_bandwidth > 0 and self.accel_filter_tau > 0:
            raise ControllerError(
                f"controller accel_filter_tau={self.accel_filter_tau!r}: must be 0 with "
                f"observer_bandwidth={self.observer_bandwidth!r} (the observer replaces the "
                "differentiator and its low-pass)")


def fuzzy_u_max(params: ControllerParams) -> float:
    """The output universe (V) of the kind's fuzzy map: ifsmc has its own (docs/ifsmc.md:
    its larger surface gain damps the sampled d-q current mode that the integral excites)."""
    return params.ifsmc_u_max if params.kind == "ifsmc" else params.fuzzy_u_max


MAX_DELAY_COMPENSATION = 100  # samples
PREDICT_SUBSTEPS = 8  # RK4 steps per sample of the current predictor: ω_e Ts ≈ 1.8 rad at cruise


def _current_stage(_t: float, y: Sequence[float], dy: Sequence[float] | None, c: float,
                   args: tuple[PMSM, float, float, float]) -> tuple[float, float]:
    """The motor's current rates in ``integrator.rk4``'s stage form (speed held)."""
    m, w_e, v_d, v_q = args
    i_d, i_q = (y[0], y[1]) if dy is None else (y[0] + c * dy[0], y[1] + c * dy[1])
    return current_rates(m, i_d, i_q, w_e, v_d, v_q)


def predict_currents(motor: PMSM, i_d: float, i_q: float, w_e: float,
                     commands: Sequence[tuple[float, float]], ts: float) -> tuple[float, float]:
    """(i_d, i_q) (A) after the held ``commands`` [(v_d, v_q), ...] (V), one per period ``ts``
    (s), from ``i_d``, ``i_q`` at electrical speed ``w_e`` (rad/s, held): the nominal motor's
    ODE (``epw_plant.pmsm``), RK4."""
    y = [i_d, i_q]
    h = ts / PREDICT_SUBSTEPS
    for v_d, v_q in commands:
        y = rk4(_current_stage, 0.0, y, h, PREDICT_SUBSTEPS, (motor, w_e, v_d, v_q))
    return y[0], y[1]


class Measurement(NamedTuple):
    """What the drive measures at one sample: wheel angle (rad), wheel speed (rad/s), currents."""

    alpha: tuple[float, float]
    omega: tuple[float, float]
    i_d: tuple[float, float]
    i_q: tuple[float, float]


class Command(NamedTuple):
    """Controller output: d-q voltages (V) and the sliding surfaces (m/s²), (right, left)."""

    v_d: tuple[float, float]
    v_q: tuple[float, float]
    sigma: tuple[float, float]


class SlidingModeController:
    """Discrete-time SMC / FSMC of both wheels at sample period ``ts``.

    ``update(meas, ref0, ref1)`` takes the measurement at t_k and the reference at t_k and
    t_k + ts, each ``(positions, velocities, accelerations)`` of (right, left) in rad, rad/s,
    rad/s², and returns the command held over [t_k, t_k + ts].
    """

    def __init__(self, model: EPWParams, params: ControllerParams, ts: float) -> None:
        positive("controller ts", ts, unit="s", error=ControllerError)
        self.model = model
        self.ts = float(ts)
        self.retune(params)
        p = model
        self._gain = p.L_q / (p.R * p.P * p.phi_f)
        self._a, self._b, self._c = p.a, p.b, p.c
        self._pw = p.P / (p.gear_ratio * p.R)  # P Ω per wheel speed (m/s)
        self._prev: tuple[float, float, float, float] | None = None
        self._e_acc = [0.0, 0.0]
        self._u_int = [0.0, 0.0]  # ifsmc's integral voltage u_I (V), right, left
        self._motor = PMSM.from_params(model)
        self._sent: deque[Command] = deque()  # commands still in the drive's delay
        # the currents (i_d, i_q right, i_d, i_q left, A) predicted for this sample at the
        # last one (delay_correction)
        self._one_step: list[float] | None = None
        self._pred_err = [0.0, 0.0, 0.0, 0.0]  # its mean error over one sample (A), same order
        self._observer: WheelObserver | None = None
        self._tune_observer()

    def _tune_observer(self) -> None:
        """The wheel observer for ``observer_bandwidth`` (None when 0); a retune keeps its
        state and changes its gains."""
        bw, m = self.params.observer_bandwidth, self.model
        if bw <= 0:
            self._observer = None
        elif self._observer is None:
            self._observer = WheelObserver(self._a, self._b, self._c, m.R * m.P * m.phi_f,
                                           bw, self.ts)
        else:
            self._observer.gains = observer_gains(bw, self.ts)

    def retune(self, params: ControllerParams) -> None:
        """New gains / robust term from the next step on; the differentiator history and
        the integral voltage (V) stay, so retuning mid-run does not kick the command."""
        fuzzy = (
            FuzzyMap(FuzzyParams(sigma_max=params.fuzzy_sigma_max, u_max=fuzzy_u_max(params)))
            if params.kind in FUZZY_KINDS
            else None
        )
        self.params = params
        self.fuzzy = fuzzy
        # the share of eq. (31)'s decoupling the law applies (ifsmc_decoupling; 1 for the
        # paper's kinds)
        self._decoupling = params.ifsmc_decoupling if params.kind == "ifsmc" else 1.0
        self._id_gain = params.ifsmc_id_gain if params.kind == "ifsmc" else 0.0
        if hasattr(self, "_observer"):
            self._tune_observer()

    def reset(self) -> None:
        """Forget the differentiator history and the integral (start of a run)."""
        self._prev = None
        self._e_acc = [0.0, 0.0]
        self._u_int = [0.0, 0.0]
        self._sent.clear()
        self._one_step = None
        self._pred_err = [0.0, 0.0, 0.0, 0.0]
        if self._observer is not None:
            self._observer.state = None

    def predicted(self, meas: Measurement) -> Measurement:
        """``meas`` with the d-q currents the nominal motor reaches by the time the coming
        command acts: ``delay_compensation`` d samples later, under the d commands still in the
        drive's delay (the first d samples: 0 V). The fast electrical states are the ones a
        delay destabilises (ω_e Ts ≈ 1.8 rad of d-q coupling per sample at cruise, which the
        law's decoupling terms would act on one sample late); speed and position stay.

        ``delay_correction`` κ > 0 adds d times the nominal motor's mean error over one
        sample: the exponential mean, of weight κ, of the measured currents minus their
        one-sample prediction from the sample before. A back-EMF, resistance or inductance
        error of the nominal motor moves the currents by about the same amount every
        sample; the mean carries that into the prediction and averages the sensors' noise."""
        d = self.params.delay_compensation
        sent = self._sent
        while len(sent) > d:
            sent.popleft()
        pw = self._pw * self.model.R  # P Ω per wheel speed (rad/s)
        kc = self.params.delay_correction
        last = self._one_step
        i_d, i_q, one = [], [], []
        for w in range(2):
            cmds = [(0.0, 0.0)] * (d - len(sent)) + [(c.v_d[w], c.v_q[w]) for c in sent]
            w_e = pw * meas.omega[w]
            if kc <= 0:  # (the same RK4 steps as below, without keeping the first's end)
                a, b = predict_currents(self._motor, meas.i_d[w], meas.i_q[w], w_e, cmds,
                                        self.ts)
            else:
                a, b = predict_currents(self._motor, meas.i_d[w], meas.i_q[w], w_e, cmds[:1],
                                        self.ts)
                one += [a, b]
                a, b = predict_currents(self._motor, a, b, w_e, cmds[1:], self.ts)
                err = self._pred_err
                if last is not None:  # the nominal motor's error over the last sample
                    err[2 * w] += kc * (meas.i_d[w] - last[2 * w] - err[2 * w])
                    err[2 * w + 1] += kc * (meas.i_q[w] - last[2 * w + 1] - err[2 * w + 1])
                a += d * err[2 * w]  # once per sample ahead
                b += d * err[2 * w + 1]
            i_d.append(a)
            i_q.append(b)
        self._one_step = one if kc > 0 else None
        return Measurement(meas.alpha, meas.omega, (i_d[0], i_d[1]), (i_q[0], i_q[1]))

    def robust(self, sigma: float) -> float:
        """Robust voltage term U_c(σ) (V)."""
        if self.fuzzy is not None:
            return self.fuzzy(sigma)
        u = self.params.smc_gain
        return -u if sigma > 0 else u  # -U sgn(σ) with sgn(0) = -1, eq. (26)

    def update(
        self,
        meas: Measurement,
        ref0: tuple[tuple[float, float], tuple[float, float], tuple[float, float]],
        ref1: tuple[tuple[float, float], tuple[float, float], tuple[float, float]],
    ) -> Command:
        """One control step."""
        if self.params.delay_compensation:
            meas = self.predicted(meas)
            cmd = self._law(meas, ref0, ref1)
            self._sent.append(cmd)
            return cmd
        return self._law(meas, ref0, ref1)

    def _law(
        self,
        meas: Measurement,
        ref0: tuple[tuple[float, float], tuple[float, float], tuple[float, float]],
        ref1: tuple[tuple[float, float], tuple[float, float], tuple[float, float]],
    ) -> Command:
        """The law at the measurement ``meas`` (see the module doc)."""
        p = self.model
        cp = self.params
        R = p.R
        ts = self.ts
        s = (meas.alpha[0] * R, meas.alpha[1] * R)
        ds = (meas.omega[0] * R, meas.omega[1] * R)
        (pr0, pl0), (vr0, vl0), (ar0, al0) = ref0
        ar1, al1 = ref1[2]
        e = (s[0] - pr0 * R, s[1] - pl0 * R)
        de = (ds[0] - vr0 * R, ds[1] - vl0 * R)
        jff = ((ar1 - ar0) * R / ts, (al1 - al0) * R / ts)
        prev = self._prev
        if prev is None:
            dde_raw = (0.0, 0.0)
            acc_raw = (ar0 * R, al0 * R)
        else:
            dde_raw = ((de[0] - prev[0]) / ts, (de[1] - prev[1]) / ts)
            acc_raw = ((ds[0] - prev[2]) / ts, (ds[1] - prev[3]) / ts)
        self._prev = (de[0], de[1], ds[0], ds[1])
        tau = cp.accel_filter_tau
        if tau > 0 and prev is not None:
            beta = tau / (tau + ts)
            dde = (
                beta * self._e_acc[0] + (1 - beta) * dde_raw[0],
                beta * self._e_acc[1] + (1 - beta) * dde_raw[1],
            )
        else:
            dde = dde_raw
        self._e_acc = [dde[0], dde[1]]
        # S'' estimate consistent with e'': reference acceleration over the same interval
        acc = (acc_raw[0] - dde_raw[0] + dde[0], acc_raw[1] - dde_raw[1] + dde[1])
        obs = self._observer
        if obs is not None:  # speeds and accelerations from the wheel observer
            ds, acc = obs.update(s, ds, meas.i_q, (ar0 * R, al0 * R))
            de = (ds[0] - vr0 * R, ds[1] - vl0 * R)
            dde = (acc[0] - ar0 * R, acc[1] - al0 * R)
        kr, kl = cp.k_right, cp.k_left
        sig_r = kr * kr * e[0] + 2.0 * kr * de[0] + dde[0]
        sig_l = kl * kl * e[1] + 2.0 * kl * de[1] + dde[1]
        jdes_r = jff[0] - kr * kr * de[0] - 2.0 * kr * dde[0]
        jdes_l = jff[1] - kl * kl * de[1] - 2.0 * kl * dde[1]
        a, b, c, g, pw = self._a, self._b, self._c, self._gain, self._pw
        R_s, L_d, L_q, phi_f = p.R_s, p.L_d, p.L_q, p.phi_f
        (i_dr, i_dl), (i_qr, i_ql) = meas.i_d, meas.i_q
        v_qr = (
            g * (a * jdes_r + b * jdes_l + c * acc[0])
            + R_s * i_qr
            + pw * ds[0] * (phi_f + L_d * i_dr)
            + self.robust(sig_r)
        )
        v_ql = (
            g * (a * jdes_l + b * jdes_r + c * acc[1])
            + R_s * i_ql
            + pw * ds[1] * (phi_f + L_d * i_dl)
            + self.robust(sig_l)
        )
        l_dec = L_q * self._decoupling
        v_dr = -pw * ds[0] * l_dec * i_qr - self._id_gain * i_dr
        v_dl = -pw * ds[1] * l_dec * i_ql - self._id_gain * i_dl
        if self.integrates():
            v_qr, v_ql = self.integral((sig_r, sig_l), (v_dr, v_dl), (v_qr, v_ql))
        return Command((v_dr, v_dl), (v_qr, v_ql), (sig_r, sig_l))

    def integrates(self) -> bool:
        """Whether the law has the integral term (kind ifsmc)."""
        return self.params.kind == "ifsmc"

    def integral(self, sigma: tuple[float, float], v_d: tuple[float, float],
                 v_q: tuple[float, float]) -> tuple[float, float]:
        """ifsmc: ``v_q`` (V) with the integral voltage u_I of this sample added; u_I then
        steps on with the surfaces ``sigma`` (m/s²) under this command
        (``epw_controller.integral``)."""
        cp = self.params
        u = self._u_int
        out = (v_q[0] + u[0], v_q[1] + u[1])
        k_i, lim, v_max, ts = cp.integral_gain, cp.integral_limit, cp.v_inverter, self.ts
        self._u_int = [integral_step(u[w], sigma[w], v_d[w], out[w], k_i, ts, lim, v_max)
                       for w in (0, 1)]
        return out
