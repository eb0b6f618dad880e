"""What a drive measures and how late it acts: encoder, current sensors, computation delay.

Pure (no middleware); the plant (``epw_plant.plant.Plant``) owns one ``SensorModel`` and one
``CommandDelay``, so the plant node and the offline loop measure and act alike. Each part is
off at its default (the paper scenario's ``sensors`` section): then the plant publishes its
exact state and applies the command of sample k over [t_k, t_k+1], as before.

- **Encoder** (``encoder_lines`` N > 0): incremental, on the *motor* shaft, quadrature x4, so
  4N counts per motor revolution. The model's motor drives its wheel through the gear σ
  (``gear_ratio``, wheel/motor = 0.03: the motor turns 1/σ ≈ 33 times per wheel turn), so a
  count is 2π/(4N) rad at the motor and σ·2π/(4N) at the wheel (2,500 lines: 6.3e-4 rad motor,
  1.9e-5 rad ≈ 3.2 µm of rim at the wheel). Counts = floor(θ_m / count) from 0 at t = 0;
  position = counts · count; speed = Δcounts · count / Ts over the last sample (0 at sample 0),
  as a drive does (one count per sample is 3.2 mm/s of rim at Ts = 1 ms).
- **Current sensors** (``current_noise`` σ > 0 or an offset ≠ 0): three phase sensors per
  motor, each with Gaussian noise σ (A) and an offset (A) of phase a, b, c (the same three
  offsets on both motors). The true d-q currents go to phases a, b, c at the true electrical
  angle θ_e = P θ_m (power-invariant transform, as the model), the sensors add their errors,
  and the drive transforms back at its *measured* angle (the encoder's, when it is on). White
  noise σ per phase is white noise σ on each of i_d, i_q; a phase offset is a fixed vector in
  the stator frame, so a ripple at the electrical frequency in d-q.
- **Computation delay** (``delay_samples`` d): the command computed from sample k is applied
  over [t_k+d, t_k+d+1] (before it: 0 V). It sits in the plant, after the drive supervisor and
  before the inverter's |V| limit, which acts on what is applied.
- **seed**: the noise is drawn in sample order from ``numpy.random.default_rng(seed)``:
  the same seed gives the same run bit for bit.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from epw_core.errors import EpwError
from epw_core.scenario_file import paper_default
from epw_core.validate import integer, non_negative, number

_DEFAULTS = paper_default("sensors")  # the field defaults' one source
_SQRT_2_3 = math.sqrt(2.0 / 3.0)
_SQRT3_2 = math.sqrt(3.0) / 2.0
OFFSET_MAX = 100.0  # A: beyond any current sensor of this drive (catches unit slips)
DELAY_MAX = 1000  # samples
SEED_MAX = 2**31 - 1  # a ROS integer parameter holds it


class SensorError(EpwError):
    """A bad sensor parameter."""


@dataclass(frozen=True)
class SensorParams:
    """Sensors and actuator of the drive (defaults: the paper scenario's ``sensors``, all
    off). Lines per motor revolution, A, samples."""

    encoder_lines: int = _DEFAULTS["encoder_lines"]  # 0 = exact angle and speed
    current_noise: float = _DEFAULTS["current_noise"]  # A, σ per phase sensor
    current_offset_a: float = _DEFAULTS["current_offset_a"]  # A
    current_offset_b: float = _DEFAULTS["current_offset_b"]  # A
    current_offset_c: float = _DEFAULTS["current_offset_c"]  # A
    delay_samples: int = _DEFAULTS["delay_samples"]  # computation delay
    seed: int = _DEFAULTS["seed"]  # of the current noise

    def __post_init__(self) -> None:
        integer("sensors encoder_lines", self.encoder_lines, lo=0, hi=10**7, error=SensorError)
        non_negative("sensors current_noise", self.current_noise, unit="A", error=SensorError)
        for ph in "abc":
            number(f"sensors current_offset_{ph}", getattr(self, f"current_offset_{ph}"),
                   lo=-OFFSET_MAX, hi=OFFSET_MAX, unit="A", error=SensorError)
        integer("sensors delay_samples", self.delay_samples, lo=0, hi=DELAY_MAX,
                error=SensorError)
        integer("sensors seed", self.seed, lo=0, hi=SEED_MAX, error=SensorError)

    @property
    def currents_on(self) -> bool:
        """The current sensors add an error."""
        return self.current_noise > 0 or any(
            getattr(self, f"current_offset_{ph}") != 0 for ph in "abc")

    @property
    def measuring(self) -> bool:
        """Some measurement differs from the exact state."""
        return self.encoder_lines > 0 or self.currents_on


class Measured(NamedTuple):
    """What the drive measures at one sample, (right, left)."""

    rotor_angle: tuple[float, float]  # rad
    rotor_speed: tuple[float, float]  # rad/s
    wheel_angle: tuple[float, float]  # rad
    wheel_speed: tuple[float, float]  # rad/s
    i_d: tuple[float, float]  # A
    i_q: tuple[float, float]  # A


def to_phases(i_d: float, i_q: float, theta_e: float) -> tuple[float, float, float]:
    """Phase currents (A) of d-q currents at electrical angle ``theta_e`` (rad), power
    invariant (inverse Park, then inverse Clarke)."""
    c, s = math.cos(theta_e), math.sin(theta_e)
    i_al = i_d * c - i_q * s
    i_be = i_d * s + i_q * c
    a = _SQRT_2_3 * i_al
    b = _SQRT_2_3 * (-0.5 * i_al + _SQRT3_2 * i_be)
    return a, b, -a - b


def to_dq(i_a: float, i_b: float, i_c: float, theta_e: float) -> tuple[float, float]:
    """d-q currents (A) of three phase currents at ``theta_e`` (rad), power invariant; the
    zero-sequence part (a sensor error common to the phases) drops out."""
    i_al = _SQRT_2_3 * (i_a - 0.5 * (i_b + i_c))
    i_be = _SQRT_2_3 * _SQRT3_2 * (i_b - i_c)
    c, s = math.cos(theta_e), math.sin(theta_e)
    return i_al * c + i_be * s, -i_al * s + i_be * c


class SensorModel:
    """The drive's measurements, one call of ``measure`` per sample in sample order (its
    encoder differences and its noise stream depend on the order, not on wall time)."""

    def __init__(self, params: SensorParams, pole_pairs: int, gear_ratio: float,
                 ts: float) -> None:
        self.params = params
        self.pole_pairs = pole_pairs
        self.gear_ratio = gear_ratio
        self.ts = ts
        n = params.encoder_lines
        self.count = 2.0 * math.pi / (4 * n) if n > 0 else 0.0  # rad of motor per count
        self._prev: tuple[int, int] | None = None
        self._rng = np.random.default_rng(params.seed)
        self._offset = (params.current_offset_a, params.current_offset_b,
                        params.current_offset_c)

    def encoder(self, theta_m: Sequence[float]) -> tuple[tuple[int, int], tuple[float, float],
                                                         tuple[float, float]]:
        """Counts, measured motor angles (rad) and speeds (rad/s) of true motor angles."""
        q = self.count
        counts = (math.floor(theta_m[0] / q), math.floor(theta_m[1] / q))
        prev = self._prev if self._prev is not None else counts
        self._prev = counts
        angle = (counts[0] * q, counts[1] * q)
        speed = ((counts[0] - prev[0]) * q / self.ts, (counts[1] - prev[1]) * q / self.ts)
        return counts, angle, speed

    def currents(self, i_d: Sequence[float], i_q: Sequence[float], theta_e: Sequence[float],
                 theta_e_meas: Sequence[float]) -> tuple[tuple[float, float],
                                                         tuple[float, float]]:
        """Measured (i_d, i_q) pairs of the true ones: phases at the true angle, sensor
        noise and offsets, back at the measured angle."""
        p = self.params
        noise = (self._rng.standard_normal(6) * p.current_noise).tolist() \
            if p.current_noise > 0 else [0.0] * 6
        oa, ob, oc = self._offset
        out_d, out_q = [], []
        for w in range(2):
            a, b, c = to_phases(i_d[w], i_q[w], theta_e[w])
            n = noise[3 * w:3 * w + 3]
            d, q = to_dq(a + oa + n[0], b + ob + n[1], c + oc + n[2], theta_e_meas[w])
            out_d.append(d)
            out_q.append(q)
        return (out_d[0], out_d[1]), (out_q[0], out_q[1])

    def measure(self, theta_m: Sequence[float], omega_m: Sequence[float],
                i_d: Sequence[float], i_q: Sequence[float]) -> Measured:
        """The measurements of the next sample from the true motor angles (rad), speeds
        (rad/s) and d-q currents (A), (right, left)."""
        p = self.params
        if p.encoder_lines > 0:
            _, angle, speed = self.encoder(theta_m)
        else:
            angle, speed = (theta_m[0], theta_m[1]), (omega_m[0], omega_m[1])
        if p.currents_on:
            pp = self.pole_pairs
            i_d_m, i_q_m = self.currents(i_d, i_q, (pp * theta_m[0], pp * theta_m[1]),
                                         (pp * angle[0], pp * angle[1]))
        else:
            i_d_m, i_q_m = (i_d[0], i_d[1]), (i_q[0], i_q[1])
        g = self.gear_ratio
        return Measured(angle, speed, (angle[0] * g, angle[1] * g),
                        (speed[0] * g, speed[1] * g), i_d_m, i_q_m)


class CommandDelay:
    """The computation delay: ``push`` the command of sample k, get the one to apply now (the
    command of sample k - d; zeros before the first). d = 0: the command itself."""

    def __init__(self, samples: int, idle: Sequence[float]) -> None:
        self.samples = samples
        self._queue: deque[tuple[float, ...]] = deque(tuple(idle) for _ in range(samples))

    def push(self, cmd: Sequence[float]) -> tuple[float, ...]:
        """Queue ``cmd``; the command due over the coming period."""
        if not self.samples:
            return tuple(cmd)
        self._queue.append(tuple(cmd))
        return self._queue.popleft()

    def peek(self, cmd: Sequence[float]) -> tuple[float, ...]:
        """What ``push(cmd)`` would return, without queueing."""
        return self._queue[0] if self.samples else tuple(cmd)
